//! `vv stereo`: the stereo family (OpenCV's StereoBM, byte for byte).

use crate::args::{context, open_cv_gray, BackendArg};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::stereo::PreFilter;
use vehicle_vision::{Error, Image, Result};

#[derive(Args, Clone)]
pub struct BmArgs {
    /// Smallest disparity searched, px.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    min_disp: i32,
    /// Disparities searched (a positive multiple of 16).
    #[arg(long, default_value_t = 64)]
    num_disp: i32,
    /// Block side, px (odd, 5..=255).
    #[arg(long, default_value_t = 15)]
    block: i32,
    /// Prefilter.
    #[arg(long, value_enum, default_value = "xsobel")]
    prefilter: PreFilter,
    /// Normalized prefilter window, px (odd, 5..=255).
    #[arg(long, default_value_t = 9)]
    prefilter_size: i32,
    /// Prefilter clip (1..=63).
    #[arg(long, default_value_t = 31)]
    prefilter_cap: i32,
    /// Least texture sum over a block.
    #[arg(long, default_value_t = 10)]
    texture: i32,
    /// Uniqueness ratio, % (0..=100).
    #[arg(long, default_value_t = 15)]
    uniqueness: i32,
    /// Left-right check tolerance, px (negative: off).
    #[arg(long, default_value_t = -1, allow_negative_numbers = true)]
    disp12: i32,
    /// Speckle filter: largest region removed, px (0: off).
    #[arg(long, default_value_t = 0)]
    speckle_window: i32,
    /// Speckle filter: largest step inside a region, 1/16 px.
    #[arg(long, default_value_t = 0)]
    speckle_range: i32,
}

impl BmArgs {
    /// The StereoBM parameters of these flags.
    pub fn params(&self) -> vehicle_vision::stereo::StereoBmParams {
        use vehicle_vision::stereo::StereoBmParams;
        StereoBmParams {
            min_disparity: self.min_disp,
            num_disparities: self.num_disp,
            block_size: self.block,
            prefilter: self.prefilter,
            prefilter_size: self.prefilter_size,
            prefilter_cap: self.prefilter_cap,
            texture_threshold: self.texture,
            uniqueness_ratio: self.uniqueness,
            disp12_max_diff: self.disp12,
            speckle_window_size: self.speckle_window,
            speckle_range: self.speckle_range,
        }
    }
}

#[derive(Args)]
pub struct StereoArgs {
    /// Left image (RGB converted as cv2 BGR2GRAY).
    left: PathBuf,
    /// Right image.
    right: PathBuf,
    /// Output 16-bit PNG.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    bm: BmArgs,
    /// Also write a false-colour rendering (far blue, near red, invalid black).
    #[arg(long)]
    color: Option<PathBuf>,
    /// Ground truth disparity (8-bit, 0 = unknown) to score against.
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Ground-truth levels a pixel (Middlebury: tsukuba 16, venus 8, aloe 1).
    #[arg(long, default_value_t = 1.0)]
    gt_scale: f64,
    /// Print the statistics as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl StereoArgs {
    pub fn run(self) -> Result<()> {
        let StereoArgs {
            left,
            right,
            output,
            bm,
            color,
            gt,
            gt_scale,
            json,
            backend,
        } = self;

        use vehicle_vision::stereo;
        let ctx = context(&backend)?;
        let l = open_cv_gray(&left)?;
        let r = open_cv_gray(&right)?;
        let p = bm.params();
        let t = Instant::now();
        let d = stereo::stereo_bm(&ctx, &l, &r, &p)?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let bits: Vec<u16> = d.as_slice().iter().map(|&v| v as u16).collect();
        image::ImageBuffer::<image::Luma<u16>, _>::from_raw(d.width(), d.height(), bits)
            .expect("buffer of the image's size")
            .save(&output)
            .map_err(|e| Error::Io(format!("{}: {e}", output.display())))?;
        if let Some(c) = color {
            stereo::false_colour(&d, &p).save(&c)?;
        }
        let valid: Vec<i16> = d
            .as_slice()
            .iter()
            .copied()
            .filter(|&v| v != p.invalid_value())
            .collect();
        let n = d.as_slice().len();
        let mut stats = serde_json::json!({
            "width": d.width(), "height": d.height(),
            "adapter": ctx.adapter_info().to_string(),
            "ms": ms,
            "valid_fraction": valid.len() as f64 / n as f64,
            "min_disparity_px": valid.iter().min().map(|&v| v as f64 / 16.0),
            "max_disparity_px": valid.iter().max().map(|&v| v as f64 / 16.0),
        });
        if let Some(g) = gt {
            let gt = Image::<u8>::open(&g)?;
            let e = stereo::disparity_errors(&d, &gt, gt_scale, p.invalid_value())?;
            stats["known"] = e.known.into();
            stats["invalid_fraction_of_known"] = e.invalid.into();
            stats["bad1"] = e.bad1.into();
            stats["bad2"] = e.bad2.into();
            stats["mean_abs_px"] = e.mean_abs.into();
        }
        if json {
            println!("{stats}");
        } else {
            println!(
                "{}x{} in {ms:.1} ms on {}: {:.1} % valid",
                d.width(),
                d.height(),
                ctx.adapter_info(),
                100.0 * valid.len() as f64 / n as f64
            );
            if stats.get("bad2").is_some() {
                println!(
                        "vs ground truth ({} known px): invalid {:.1} %, bad-1.0 {:.2} %, bad-2.0 {:.2} %, mean |e| {:.2} px",
                        stats["known"],
                        100.0 * stats["invalid_fraction_of_known"].as_f64().unwrap(),
                        100.0 * stats["bad1"].as_f64().unwrap(),
                        100.0 * stats["bad2"].as_f64().unwrap(),
                        stats["mean_abs_px"].as_f64().unwrap()
                    );
            }
        }
        Ok(())
    }
}
