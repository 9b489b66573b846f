//! How much a bed costs before it is generated: object counts and an estimate of the
//! memory the bed and its GPU upload take, so that a request that would not fit on a
//! laptop is refused with its estimate instead of aborting half-way
//! ([`BedParams::validate`] checks [`MAX_BED_BYTES`]).
//!
//! The per-item costs are the sizes of the structures the generator and the renderer
//! build (CPU and, on a software rasteriser, the GPU copy in system memory too),
//! rounded up; the estimate is meant to be right to within a factor of two.

use crate::bed::{MACRO_TEXEL_M, SOIL_HALF_WIDTH_M};
use crate::params::BedParams;

/// The most memory a bed may take, bytes (4 GiB): the heightfield and its mesh, the
/// albedo texture, the spears, weeds and stubs, CPU and GPU copies together.
pub const MAX_BED_BYTES: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;

/// Bytes per heightfield cell: the height (4), a mesh vertex of position and normal
/// (24) and two triangles' indices (24), on the CPU and again on the GPU.
const CELL_BYTES: f64 = 2.0 * (4.0 + 24.0 + 24.0);
/// Bytes per macro albedo texel: linear RGB while drawing (12), sRGB (4), and the
/// renderer's soil albedo, the macro map times the grain baked at the grain's 1 mm
/// texels (four per 2 mm macro texel, RGBA8): the baked upload (16) and the texture (16).
const TEXEL_BYTES: f64 = 48.0;
/// Bytes per weed: the weed and its up to 8 leaves (~200), and 8 leaf instances of
/// 64 bytes on the GPU.
const WEED_BYTES: f64 = 720.0;
/// Bytes per spear or stub: the spear (~100) and its draw instance (~150).
const SPEAR_BYTES: f64 = 250.0;
/// Bytes per clod or stone while the albedo is drawn (centre and radius).
const BLOB_BYTES: f64 = 12.0;

/// What a bed would hold and take, before it is generated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Heightfield cells.
    pub heightfield_cells: f64,
    /// Macro albedo texels.
    pub albedo_texels: f64,
    /// Crowns (upper bound: every gap at `crown_spacing_min_m`).
    pub crowns: f64,
    /// Spears (upper bound: `crowns` x the Poisson mean plus four standard deviations).
    pub spears: f64,
    /// Weeds.
    pub weeds: f64,
    /// Fern stubs.
    pub stubs: f64,
    /// Clods and stones.
    pub blobs: f64,
    /// Straw strokes (drawn into the albedo, not kept).
    pub straw: f64,
}

impl Footprint {
    /// The counts of a bed with these parameters (computed in f64, so absurd values
    /// give large finite estimates rather than overflowing).
    #[must_use]
    pub fn of(p: &BedParams) -> Self {
        let length = f64::from(p.length_m).max(0.0);
        let apron = f64::from(p.apron_m).max(0.0);
        let soil_len = length + 2.0 * apron;
        let soil_width = 2.0 * f64::from(SOIL_HALF_WIDTH_M);
        let soil_area = soil_len * soil_width;
        let bed_area = length * f64::from(p.width_m).max(0.0);
        let s = &p.soil;
        // In f32 like the generator, so that the counts agree to the cell.
        let soil_len_f32 = p.length_m + 2.0 * p.apron_m;
        let per_axis = |extent: f32, step: f32| f64::from((extent / step).ceil());
        let (nx, ny) = (per_axis(soil_len_f32, s.grid_m) + 1.0, per_axis(2.0 * SOIL_HALF_WIDTH_M, s.grid_m) + 1.0);
        let heightfield_cells = nx * ny;
        // The albedo covers the heightfield's extent, (n - 1) cells a side.
        let texels = |n: f64| (n - 1.0) * f64::from(s.grid_m) / f64::from(MACRO_TEXEL_M);
        let albedo_texels = texels(nx).ceil() * texels(ny).ceil();
        let planted = (length - 2.0 * f64::from(p.margin_m)).max(0.0);
        let crowns = (planted / f64::from(p.spears.crown_spacing_min_m)).floor() + 1.0;
        let mean = f64::from(p.spears.spears_per_crown).max(1.0);
        let spears = crowns * (mean + 4.0 * mean.sqrt());
        Self {
            heightfield_cells,
            albedo_texels,
            crowns,
            spears,
            weeds: f64::from(p.weeds.per_m2) * bed_area,
            stubs: f64::from(p.weeds.stubs_per_m2) * bed_area,
            blobs: f64::from(s.clods_per_m2 + s.stones_per_m2) * soil_area,
            straw: f64::from(s.straw_per_m2) * soil_area,
        }
    }

    /// The estimate's parts, bytes, with the key that drives each.
    #[must_use]
    pub fn parts(&self) -> [(&'static str, &'static str, f64); 6] {
        [
            ("soil heightfield cells", "bed.soil.grid_m", self.heightfield_cells * CELL_BYTES),
            ("albedo texels", "bed.length_m", self.albedo_texels * TEXEL_BYTES),
            ("spears", "bed.spears.crown_spacing_min_m", self.spears * SPEAR_BYTES),
            ("weeds", "bed.weeds.per_m2", self.weeds * WEED_BYTES),
            ("stubs", "bed.weeds.stubs_per_m2", self.stubs * SPEAR_BYTES),
            ("clods and stones", "bed.soil.clods_per_m2", self.blobs * BLOB_BYTES),
        ]
    }

    /// Estimated memory of the bed, bytes.
    #[must_use]
    pub fn bytes(&self) -> f64 {
        self.parts().iter().map(|p| p.2).sum()
    }

    /// The count and name of the part that takes the most memory, with its key.
    #[must_use]
    pub fn largest(&self) -> (&'static str, &'static str, f64) {
        let counts = [self.heightfield_cells, self.albedo_texels, self.spears, self.weeds, self.stubs, self.blobs];
        let parts = self.parts();
        let mut best = 0;
        for i in 1..parts.len() {
            if parts[i].2 > parts[best].2 {
                best = i;
            }
        }
        (parts[best].0, parts[best].1, counts[best])
    }
}

/// A byte count in a unit a person reads (kB ... TB, powers of 1000).
#[must_use]
pub fn human_bytes(b: f64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    // Beyond terabytes, an exponent reads better than more prefixes.
    if v >= 1000.0 { format!("{v:.1e} TB") } else { format!("{v:.1} {}", units[u]) }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The estimate's counts agree with what the generator builds on the default bed and
    /// on one with weeds, stubs and clods (the spear count is an upper bound).
    #[test]
    fn counts_match_a_generated_bed() {
        let mut p = BedParams::default();
        p.weeds.per_m2 = 12.0;
        p.weeds.stubs_per_m2 = 6.0;
        p.soil.clods_per_m2 = 40.0;
        let f = Footprint::of(&p);
        let bed = crate::generate(&p, 3).unwrap();
        assert_eq!(bed.soil.nx * bed.soil.ny, f.heightfield_cells as usize);
        assert_eq!(bed.weeds.len(), f.weeds.round() as usize);
        assert_eq!(bed.stubs.len(), f.stubs.round() as usize);
        assert!(bed.spears.len() as f64 <= f.spears, "{} spears > bound {}", bed.spears.len(), f.spears);
        let texels = bed.albedo.width * bed.albedo.height;
        assert!((texels as f64 - f.albedo_texels).abs() <= 0.01 * f.albedo_texels, "{texels} vs {}", f.albedo_texels);
        // The default bed is far below the limit; tens of MB.
        assert!(f.bytes() > 1e7 && f.bytes() < 2e8, "{}", human_bytes(f.bytes()));
    }

    #[test]
    fn human_bytes_picks_the_unit() {
        assert_eq!(human_bytes(512.0), "512.0 B");
        assert_eq!(human_bytes(56.0e9), "56.0 GB");
        assert_eq!(human_bytes(3.5e12), "3.5 TB");
        assert_eq!(human_bytes(2.6e26), "2.6e14 TB");
    }
}
