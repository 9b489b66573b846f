//! Step 1 of Algorithm 1 (with step 2 for one timestep in [`correspondences`]): size and
//! blank checks, CLAHE (kornia-imgproc) and AKAZE of each grey image.

use super::config::{check_config, check_prior};
use super::matching::spatial_matches;
use super::{OnlineCalibConfig, OnlineCalibError};
use crate::akaze::{self, Descriptor};
use crate::calib::{Calibration, Camera};
use image::GrayImage;
use nalgebra::Point2;

/// Features of one image: distorted pixel positions, normalised undistorted coordinates
/// and descriptors.
pub(super) struct Features {
    pub(super) px: Vec<Point2<f64>>,
    pub(super) desc: Vec<Descriptor>,
}

/// CLAHE (kornia-imgproc) of a grey image.
///
/// # Errors
/// [`OnlineCalibError::Input`] when kornia rejects the size or the parameters.
pub fn clahe(img: &GrayImage, clip_limit: f64, tiles: usize) -> Result<GrayImage, OnlineCalibError> {
    use kornia_image::{Image, ImageSize};
    let size = ImageSize { width: img.width() as usize, height: img.height() as usize };
    let bad = |e: kornia_image::ImageError| OnlineCalibError::Input(format!("CLAHE: {e}"));
    let src = Image::<u8, 1>::new(size, img.as_raw().clone()).map_err(bad)?;
    let mut dst = Image::<u8, 1>::from_size_val(size, 0).map_err(bad)?;
    kornia_imgproc::clahe::clahe(&src, &mut dst, clip_limit, (tiles, tiles)).map_err(bad)?;
    GrayImage::from_raw(img.width(), img.height(), dst.into_vec()).ok_or_else(|| OnlineCalibError::Input("CLAHE output size".into()))
}

fn grey_std(img: &GrayImage) -> f64 {
    let n = img.as_raw().len().max(1) as f64;
    let mean = img.as_raw().iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    (img.as_raw().iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// Keypoints and matches of one timestep (steps 1 and 2 of Algorithm 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Correspondences {
    /// Distorted keypoint positions per camera (px).
    pub px: [Vec<Point2<f64>>; 3],
    /// Index pairs per camera pair ([`super::PAIRS`] order).
    pub matches: [Vec<(usize, usize)>; 3],
}

/// Steps 1 and 2: CLAHE, AKAZE and (guided or brute-force) matching of the three images.
///
/// # Errors
/// [`OnlineCalibError::Input`] (sizes), [`OnlineCalibError::BlankImage`],
/// [`OnlineCalibError::Features`], [`OnlineCalibError::TooFewFeatures`], [`OnlineCalibError::Config`].
pub fn correspondences(images: [&GrayImage; 3], prior: &Calibration, cfg: &OnlineCalibConfig) -> Result<Correspondences, OnlineCalibError> {
    check_config(cfg)?;
    check_prior(prior)?;
    let feats = detect(images, prior, cfg)?;
    let matches = spatial_matches(&feats, prior, cfg);
    let [f0, f1, f2] = feats;
    Ok(Correspondences { px: [f0.px, f1.px, f2.px], matches })
}

/// Step 1 for one timestep: size and blank checks, CLAHE and AKAZE of each image (the
/// three in parallel; the error reported is the lowest camera's).
pub(super) fn detect(images: [&GrayImage; 3], prior: &Calibration, cfg: &OnlineCalibConfig) -> Result<[Features; 3], OnlineCalibError> {
    use rayon::prelude::*;
    let results: Vec<Result<Features, OnlineCalibError>> =
        images.par_iter().enumerate().map(|(i, img)| detect_one(i, img, &prior.cameras[i], cfg)).collect();
    let feats = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    feats.try_into().map_err(|_| OnlineCalibError::Input("three images".into()))
}

/// Step 1 for camera `i`'s image.
fn detect_one(i: usize, img: &GrayImage, cam: &Camera, cfg: &OnlineCalibConfig) -> Result<Features, OnlineCalibError> {
    if (img.width(), img.height()) != (cam.width, cam.height) {
        return Err(OnlineCalibError::Input(format!(
            "image {i} is {}x{}, camera {} is {}x{}",
            img.width(),
            img.height(),
            cam.name,
            cam.width,
            cam.height
        )));
    }
    let std = grey_std(img);
    if std < cfg.min_image_std {
        return Err(OnlineCalibError::BlankImage { camera: i, std });
    }
    let eq = clahe(img, cfg.clahe_clip_limit, cfg.clahe_tiles)?;
    let (kps, desc) = akaze::detect_and_describe(&eq, &cfg.akaze).map_err(|cause| OnlineCalibError::Features { camera: i, cause })?;
    if kps.len() < cfg.min_features {
        return Err(OnlineCalibError::TooFewFeatures { camera: i, found: kps.len(), required: cfg.min_features });
    }
    let px = kps.iter().map(|k| Point2::new(f64::from(k.x_px), f64::from(k.y_px))).collect();
    Ok(Features { px, desc })
}
