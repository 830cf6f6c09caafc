//! `vv color`, `vv mask`, `vv red` and `vv achromatic`: the colour family.

use crate::args::{image_command, parse_triple, BackendArg};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use vehicle_vision::color::RedParams;
use vehicle_vision::{Image, Result};

/// The target space of `vv color` (each a function of the colour family).
#[derive(Clone, Copy, ValueEnum)]
pub enum ColorArg {
    /// `color::to_gray`: luma as cv2.COLOR_RGB2GRAY.
    Gray,
    /// `color::to_hsv`: OpenCV's 8-bit HSV, H in 0..180.
    Hsv,
    /// `color::to_hsi`: HSI, H in 0..180.
    Hsi,
}

#[derive(Args)]
pub struct ColorArgs {
    /// Target space.
    #[arg(long, value_enum)]
    to: ColorArg,
    /// Input image (read as RGB).
    input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    backend: BackendArg,
}

impl ColorArgs {
    pub fn run(self) -> Result<()> {
        let ColorArgs {
            to,
            input,
            output,
            backend,
        } = self;

        let img = Image::open_rgb(&input)?;
        match to {
            ColorArg::Gray => image_command(
                &backend,
                &img,
                &output,
                "to gray",
                vehicle_vision::color::to_gray,
            ),
            ColorArg::Hsv => image_command(
                &backend,
                &img,
                &output,
                "to HSV",
                vehicle_vision::color::to_hsv,
            ),
            ColorArg::Hsi => image_command(
                &backend,
                &img,
                &output,
                "to HSI",
                vehicle_vision::color::to_hsi,
            ),
        }
    }
}

#[derive(Args)]
pub struct MaskArgs {
    /// Lower bounds H,S,V.
    #[arg(long, value_parser = parse_triple)]
    hsv_min: [u8; 3],
    /// Upper bounds H,S,V.
    #[arg(long, value_parser = parse_triple)]
    hsv_max: [u8; 3],
    /// Input image (read as RGB).
    input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    backend: BackendArg,
}

impl MaskArgs {
    pub fn run(self) -> Result<()> {
        let MaskArgs {
            hsv_min,
            hsv_max,
            input,
            output,
            backend,
        } = self;
        image_command(
            &backend,
            &Image::open_rgb(&input)?,
            &output,
            "HSV mask",
            |ctx, img| {
                ctx.run::<[u8; 3], u8>(img, |r, i| {
                    let hsv = r.to_hsv(i)?;
                    r.in_range(&hsv, hsv_min, hsv_max)
                })
            },
        )
    }
}

#[derive(Args)]
pub struct RedArgs {
    /// Input image (read as RGB).
    input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Half-width of the hue window around red, hue units (2°).
    #[arg(long, default_value_t = 10)]
    hue_window: u8,
    /// Minimum HSI saturation, 0..=255.
    #[arg(long, default_value_t = 80)]
    sat_min: u8,
    #[command(flatten)]
    backend: BackendArg,
}

impl RedArgs {
    pub fn run(self) -> Result<()> {
        let RedArgs {
            input,
            output,
            hue_window,
            sat_min,
            backend,
        } = self;

        let params = RedParams {
            hue_window,
            sat_min,
        };
        image_command(
            &backend,
            &Image::open_rgb(&input)?,
            &output,
            "red enhancement",
            |ctx, img| vehicle_vision::color::red_enhance(ctx, img, params),
        )
    }
}

#[derive(Args)]
pub struct AchromaticArgs {
    /// Input image (read as RGB).
    input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Distance from the grey diagonal, grey levels (Euclidean, RGB).
    #[arg(long, default_value_t = 30)]
    threshold: u32,
    #[command(flatten)]
    backend: BackendArg,
}

impl AchromaticArgs {
    pub fn run(self) -> Result<()> {
        let AchromaticArgs {
            input,
            output,
            threshold,
            backend,
        } = self;
        image_command(
            &backend,
            &Image::open_rgb(&input)?,
            &output,
            "achromatic mask",
            |ctx, img| vehicle_vision::color::achromatic_mask(ctx, img, threshold),
        )
    }
}
