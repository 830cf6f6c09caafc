//! `vv birdseye`: the remap family's bird's-eye view.

use crate::args::{context, done, ms, parse_pair, BackendArg, CameraFlags};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::{Image, Result};

#[derive(Args)]
pub struct BirdseyeArgs {
    /// Input image.
    input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    cam: CameraFlags,
    /// Ground X range a,b (m).
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    x_range: (f64, f64),
    /// Ground Y range c,d (m).
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    y_range: (f64, f64),
    /// Ground size of an output pixel, m.
    #[arg(long)]
    m_per_px: f64,
    #[command(flatten)]
    backend: BackendArg,
}

impl BirdseyeArgs {
    pub fn run(self) -> Result<()> {
        let BirdseyeArgs {
            input,
            output,
            cam,
            x_range,
            y_range,
            m_per_px,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let img = Image::<u8>::open(&input)?;
        let (w, h) = img.dimensions();
        let cam = cam.camera(w, h)?;
        let region = vehicle_vision::remap::BirdseyeRegion {
            x_min: x_range.0,
            x_max: x_range.1,
            y_min: y_range.0,
            y_max: y_range.1,
            m_per_px,
        };
        let t = Instant::now();
        let map = vehicle_vision::remap::birdseye_map(&cam, &region)?;
        let build = t.elapsed();
        let mut rec = ctx.recorder();
        let dmap = rec.upload_map(&map)?;
        rec.submit()?;
        let t = Instant::now();
        let out = ctx.run::<u8, u8>(&img, |r, i| r.birdseye(i, &dmap))?;
        let dt = t.elapsed();
        out.save(&output)?;
        eprintln!(
            "map built in {:.2} ms ({}x{})",
            ms(build),
            map.width(),
            map.height()
        );
        done("bird's-eye view", (w, h), dt, &output);
        Ok(())
    }
}
