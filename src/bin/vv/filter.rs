//! `vv blur`, `vv pyramid`, `vv sobel` and `vv canny`: the filter and Canny families.

use crate::args::{context, done, image_command, BackendArg};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::filter::Norm;
use vehicle_vision::{Border, Error, Image, Result};

#[derive(Args)]
pub struct BlurArgs {
    /// Input image.
    input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Kernel size: 3, 5 or 7.
    #[arg(long, default_value_t = 5)]
    ksize: u32,
    /// Sigma in pixels (0: from the size, as OpenCV).
    #[arg(long, default_value_t = 0.0)]
    sigma: f64,
    #[command(flatten)]
    backend: BackendArg,
}

impl BlurArgs {
    pub fn run(self) -> Result<()> {
        let BlurArgs {
            input,
            output,
            ksize,
            sigma,
            backend,
        } = self;
        image_command(
            &backend,
            &Image::<u8>::open(&input)?,
            &output,
            &format!("blur {ksize}x{ksize} sigma {sigma}"),
            |ctx, img| vehicle_vision::filter::gaussian_blur(ctx, img, ksize, sigma),
        )
    }
}

#[derive(Args)]
pub struct PyramidArgs {
    /// Input image.
    input: PathBuf,
    /// Output stem: `-o pyr` writes pyr_0.png, pyr_1.png, ...
    #[arg(short, long)]
    output: PathBuf,
    /// Number of levels, the input included.
    #[arg(long, default_value_t = 3)]
    levels: u32,
    #[command(flatten)]
    backend: BackendArg,
}

impl PyramidArgs {
    pub fn run(self) -> Result<()> {
        let PyramidArgs {
            input,
            output,
            levels,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let img = Image::<u8>::open(&input)?;
        let t = Instant::now();
        let pyr = vehicle_vision::filter::pyramid(&ctx, &img, levels)?;
        let dt = t.elapsed();
        let stem = output.with_extension("");
        for (i, level) in pyr.iter().enumerate() {
            let p = PathBuf::from(format!("{}_{i}.png", stem.display()));
            level.save(&p)?;
            eprintln!(
                "level {i}: {}x{} -> {}",
                level.width(),
                level.height(),
                p.display()
            );
        }
        done(
            &format!("pyramid of {levels} levels"),
            img.dimensions(),
            dt,
            &output,
        );
        Ok(())
    }
}

#[derive(Args)]
pub struct SobelArgs {
    /// Input image.
    input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Order in x (0..=2).
    #[arg(long, default_value_t = 1)]
    dx: u32,
    /// Order in y (0..=2).
    #[arg(long, default_value_t = 0)]
    dy: u32,
    /// Border: reflect101 (OpenCV's default) or replicate.
    #[arg(long, value_enum, default_value = "reflect101")]
    border: Border,
    /// Write the magnitude of (dx=1, dy=0) and (dx=0, dy=1) instead.
    #[arg(long, value_enum)]
    magnitude: Option<Norm>,
    /// Write a 16-bit PNG of value + 32768 instead of |value| clamped to 255.
    #[arg(long)]
    raw16: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl SobelArgs {
    pub fn run(self) -> Result<()> {
        let SobelArgs {
            input,
            output,
            dx,
            dy,
            border,
            magnitude,
            raw16,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let img = Image::<u8>::open(&input)?;
        let t = Instant::now();
        let values: Vec<i32> = match magnitude {
            None => vehicle_vision::filter::sobel(&ctx, &img, dx, dy, 3, border)?
                .into_vec()
                .into_iter()
                .map(i32::from)
                .collect(),
            Some(n) => {
                let gx = vehicle_vision::filter::sobel(&ctx, &img, 1, 0, 3, border)?;
                let gy = vehicle_vision::filter::sobel(&ctx, &img, 0, 1, 3, border)?;
                match n {
                    Norm::L1 | Norm::L2 => {
                        vehicle_vision::filter::magnitude::<u16>(&ctx, &gx, &gy, n)?
                            .into_vec()
                            .into_iter()
                            .map(i32::from)
                            .collect()
                    }
                    // At most 2 x 1020², well inside an i32.
                    Norm::L2Squared => vehicle_vision::filter::magnitude::<u32>(&ctx, &gx, &gy, n)?
                        .into_vec()
                        .into_iter()
                        .map(|v| v as i32)
                        .collect(),
                }
            }
        };
        let dt = t.elapsed();
        let (w, h) = img.dimensions();
        if raw16 {
            let data = values
                .iter()
                .map(|&v| (v + 32768).clamp(0, 65535) as u16)
                .collect();
            let img16 = Image::<u16>::from_vec(w, h, data)?;
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from(&img16)
                .save(&output)
                .map_err(|e| Error::Io(format!("{}: {e}", output.display())))?;
        } else {
            let data = values
                .iter()
                .map(|&v| v.unsigned_abs().min(255) as u8)
                .collect();
            Image::<u8>::from_vec(w, h, data)?.save(&output)?;
        }
        done("sobel", (w, h), dt, &output);
        Ok(())
    }
}

#[derive(Args)]
pub struct CannyArgs {
    /// Input image.
    input: PathBuf,
    /// Output PNG (255 on edges).
    #[arg(short, long)]
    output: PathBuf,
    /// Low threshold (gradient units).
    #[arg(long, default_value_t = 50.0)]
    low: f64,
    /// High threshold (gradient units).
    #[arg(long, default_value_t = 150.0)]
    high: f64,
    /// Euclidean gradient magnitude.
    #[arg(long)]
    l2: bool,
    /// Gaussian blur of this size (3, 5, 7) first.
    #[arg(long)]
    blur: Option<u32>,
    #[command(flatten)]
    backend: BackendArg,
}

impl CannyArgs {
    pub fn run(self) -> Result<()> {
        let CannyArgs {
            input,
            output,
            low,
            high,
            l2,
            blur,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let img = Image::<u8>::open(&input)?;
        let t = Instant::now();
        let out = match blur {
            Some(k) => vehicle_vision::canny::blur_canny(&ctx, &img, k, low, high, l2)?,
            None => vehicle_vision::canny::canny(&ctx, &img, low, high, l2)?,
        };
        let dt = t.elapsed();
        out.save(&output)?;
        let edges = out.as_slice().iter().filter(|&&v| v != 0).count();
        done(
            &format!(
                "canny {low}/{high}{} ({edges} edge pixels)",
                if l2 { " L2" } else { "" }
            ),
            img.dimensions(),
            dt,
            &output,
        );
        Ok(())
    }
}
