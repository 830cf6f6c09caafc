//! `vv morph` and `vv bgcomp`: the morphology family.

use crate::args::{context, image_command, ms, parse_size, BackendArg};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::morphology::{BackgroundParams, MorphOp, Shape, StructuringElement};
use vehicle_vision::{Image, Result};

#[derive(Args)]
pub struct MorphArgs {
    /// Operation.
    #[arg(long, value_enum, default_value = "erode")]
    op: MorphOp,
    /// Structuring element shape.
    #[arg(long, value_enum, default_value = "rect")]
    shape: Shape,
    /// Structuring element size WxH in pixels.
    #[arg(long, default_value = "3x3", value_parser = parse_size)]
    size: (u32, u32),
    /// How many times the operation is applied.
    #[arg(long, default_value_t = 1)]
    iterations: u32,
    /// Input image.
    input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    backend: BackendArg,
}

impl MorphArgs {
    pub fn run(self) -> Result<()> {
        let MorphArgs {
            op,
            shape,
            size,
            iterations,
            input,
            output,
            backend,
        } = self;

        let img = Image::<u8>::open(&input)?;
        let se = StructuringElement {
            shape,
            width: size.0,
            height: size.1,
        };
        image_command(
            &backend,
            &img,
            &output,
            &format!("{op:?} {se:?} x{iterations}"),
            |ctx, img| vehicle_vision::morphology::morphology(ctx, img, op, se, iterations),
        )
    }
}

#[derive(Args)]
pub struct BgcompArgs {
    /// Input image (default: a built-in synthetic 176x144 floor-line frame).
    input: Option<PathBuf>,
    /// Output PNG.
    #[arg(short, long, default_value = "bgcomp.png")]
    output: PathBuf,
    /// Neighbour distance of the noise filter, pixels.
    #[arg(long, default_value_t = 1)]
    n_small: u32,
    /// Neighbour distance of the background estimate, pixels.
    #[arg(long, default_value_t = 10)]
    n_large: u32,
    /// Repetitions of the large max and min.
    #[arg(long, default_value_t = 2)]
    repeat: u32,
    #[command(flatten)]
    backend: BackendArg,
}

impl BgcompArgs {
    pub fn run(self) -> Result<()> {
        let BgcompArgs {
            input,
            output,
            n_small,
            n_large,
            repeat,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let (img, what) = match &input {
            Some(p) => (Image::<u8>::open(p)?, p.display().to_string()),
            None => (
                vehicle_vision::cpu::synthetic::floor_line_frame(176, 144, 1)?.image,
                "built-in synthetic floor-line frame".to_string(),
            ),
        };
        let params = BackgroundParams {
            n_small,
            n_large,
            repeat,
        };
        // The first call compiles the pipelines; report a warm call too.
        let t = Instant::now();
        let out = vehicle_vision::morphology::background_compensation(&ctx, &img, &params)?;
        let first = t.elapsed();
        let t = Instant::now();
        vehicle_vision::morphology::background_compensation(&ctx, &img, &params)?;
        let warm = t.elapsed();
        out.save(&output)?;
        println!(
                "background compensation of {what} ({}x{}) on {}: {:.2} ms per frame, upload and download included (first call {:.2} ms{}) -> {}",
                img.width(),
                img.height(),
                ctx.adapter_info(),
                ms(warm),
                ms(first),
                if ctx.is_gpu() { ", with pipeline compilation" } else { "" },
                output.display()
            );
        Ok(())
    }
}
