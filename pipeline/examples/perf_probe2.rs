//! Probe: cost split of the colour map (conversion vs lookups).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs, clippy::cast_possible_truncation, clippy::cast_sign_loss)]
use std::hint::black_box;
use std::time::Instant;

fn conv_only(src: &[u8], y: &mut [u8], cb: &mut [u8], cr: &mut [u8]) {
    const HALF: i32 = 1 << 13;
    for (k, px) in src.chunks_exact(3).enumerate() {
        let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
        y[k] = ((4899 * r + 9617 * g + 1868 * b + HALF) >> 14).clamp(0, 255) as u8;
        cb[k] = (((-2765 * r - 5427 * g + 8192 * b + HALF) >> 14) + 128).clamp(0, 255) as u8;
        cr[k] = (((8192 * r - 6860 * g - 1332 * b + HALF) >> 14) + 128).clamp(0, 255) as u8;
    }
}

fn conv_f32(src: &[u8], out: &mut [u8], lut: &[[i32; 256]; 3]) {
    const B: usize = 64;
    let (mut y, mut cb, mut cr) = ([0u8; B], [0u8; B], [0u8; B]);
    for (s, d) in src.chunks(3 * B).zip(out.chunks_mut(B)) {
        let n = d.len();
        let mut rr = [0f32; B];
        let mut gg = [0f32; B];
        let mut bb = [0f32; B];
        for k in 0..n {
            rr[k] = f32::from(s[3 * k]);
            gg[k] = f32::from(s[3 * k + 1]);
            bb[k] = f32::from(s[3 * k + 2]);
        }
        for k in 0..B {
            y[k] = (0.299 * rr[k] + 0.587 * gg[k] + 0.114 * bb[k] + 0.5) as u8;
            cb[k] = (-0.168_736 * rr[k] - 0.331_264 * gg[k] + 0.5 * bb[k] + 128.5) as u8;
            cr[k] = (0.5 * rr[k] - 0.418_688 * gg[k] - 0.081_312 * bb[k] + 128.5) as u8;
        }
        for k in 0..n {
            let acc = lut[0][y[k] as usize] + lut[1][cb[k] as usize] + lut[2][cr[k] as usize];
            d[k] = ((acc + 128) >> 8).clamp(0, 255) as u8;
        }
    }
}

fn main() {
    let n = 600_000usize;
    let src: Vec<u8> = (0..3 * n).map(|i| ((i * 2_654_435_761usize) >> 13) as u8).collect();
    let (mut y, mut cb, mut cr) = (vec![0u8; n], vec![0u8; n], vec![0u8; n]);
    let mut lut = [[0i32; 256]; 3];
    for (c, t) in lut.iter_mut().enumerate() {
        for (v, e) in t.iter_mut().enumerate() {
            *e = (v as i32 * (c as i32 + 1) * 37) % 4000 - 2000;
        }
    }
    let t = Instant::now();
    for _ in 0..10 {
        conv_only(&src, &mut y, &mut cb, &mut cr);
        black_box(&y);
    }
    println!("conv only {:.2} ns/px", t.elapsed().as_secs_f64() * 1e9 / (10 * n) as f64);
    let t = Instant::now();
    let mut out = vec![0u8; n];
    for _ in 0..10 {
        for k in 0..n {
            let acc = lut[0][y[k] as usize] + lut[1][cb[k] as usize] + lut[2][cr[k] as usize];
            out[k] = ((acc + 128) >> 8).clamp(0, 255) as u8;
        }
        black_box(&out);
    }
    println!("lut only {:.2} ns/px", t.elapsed().as_secs_f64() * 1e9 / (10 * n) as f64);
    let t = Instant::now();
    for _ in 0..10 {
        conv_f32(&src, &mut out, &lut);
        black_box(&out);
    }
    let img = image::RgbImage::from_raw(1000, 600, src.clone()).unwrap();
    let model = pipeline::probability::ColourModel::fit(&img, (0, 0, 1000, 600), &pipeline::config::ProbabilityConfig::default()).unwrap();
    let t2 = Instant::now();
    let mut ycc: [Vec<u8>; 3] = Default::default();
    for _ in 0..10 {
        model.map_row(&src, &mut out, &mut ycc);
        black_box(&out);
    }
    println!("map_row {:.2} ns/px", t2.elapsed().as_secs_f64() * 1e9 / (10 * n) as f64);
    let spans = vec![(0u32, 1000u32); 600];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let t3 = Instant::now();
    pool.install(|| {
        for _ in 0..10 {
            model.map_crop_spans(&img, (0, 0, 1000, 600), &spans, &mut out).unwrap();
            black_box(&out);
        }
    });
    println!("map_crop_spans {:.2} ns/px", t3.elapsed().as_secs_f64() * 1e9 / (10 * n) as f64);
    println!("f32 blocked {:.2} ns/px", t.elapsed().as_secs_f64() * 1e9 / (10 * n) as f64);
}
