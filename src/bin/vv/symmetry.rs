//! `vv symmetry`: the symmetry family's axes and column histogram.

use crate::args::{context, ms, BackendArg};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::symmetry::Selection;
use vehicle_vision::{Border, Image, Result};

#[derive(Args)]
pub struct SymmetryArgs {
    /// Input image.
    input: PathBuf,
    /// Which pixels vote: vertical or horizontal edges, or the vehicle mode (strong in
    /// one gradient component and weak in the other).
    #[arg(long, value_enum, default_value = "vertical")]
    mode: Selection,
    /// Threshold on the response to vertical edges (|Sobel dx|).
    #[arg(long, default_value_t = 100)]
    tv: i32,
    /// Threshold on the response to horizontal edges (|Sobel dy|).
    #[arg(long, default_value_t = 100)]
    th: i32,
    /// Pairs closer than this do not vote, px.
    #[arg(long, default_value_t = 4)]
    dmin: u32,
    /// Pairs this far apart or more do not vote, px.
    #[arg(long, default_value_t = 100)]
    dmax: u32,
    /// Fewest votes of an axis.
    #[arg(long, default_value_t = 50)]
    threshold: u32,
    /// Most axes.
    #[arg(long, default_value_t = 10)]
    max_axes: usize,
    /// Print the axes as JSON: [{"x", "votes", "y_min", "y_max"}], x in px (maybe a half).
    #[arg(long)]
    json: bool,
    /// Plot the column histogram S under the image as a PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

impl SymmetryArgs {
    pub fn run(self) -> Result<()> {
        let SymmetryArgs {
            input,
            mode,
            tv,
            th,
            dmin,
            dmax,
            threshold,
            max_axes,
            json,
            plot,
            backend,
        } = self;

        use vehicle_vision::symmetry::{EdgeKind, SymmetryParams};
        let ctx = context(&backend)?;
        let img = Image::<u8>::open(&input)?;
        let t = Instant::now();
        let gv = vehicle_vision::filter::sobel(&ctx, &img, 1, 0, 3, Border::Reflect101)?;
        let gh = vehicle_vision::filter::sobel(&ctx, &img, 0, 1, 3, Border::Reflect101)?;
        let p = SymmetryParams {
            mode,
            kind: if mode == Selection::Horizontal {
                EdgeKind::Horizontal
            } else {
                EdgeKind::Vertical
            },
            tv,
            th,
            d_min: dmin,
            d_max: dmax,
        };
        let (axes, s) = vehicle_vision::symmetry::symmetry_axes(
            &ctx, &gv, &gh, &p, None, threshold, 4, max_axes,
        )?;
        let dt = t.elapsed();
        if json {
            let v: Vec<serde_json::Value> = axes
                    .iter()
                    .map(|a| serde_json::json!({"x": a.x, "votes": a.votes, "y_min": a.y_min, "y_max": a.y_max}))
                    .collect();
            println!("{}", serde_json::Value::Array(v));
        } else {
            for a in &axes {
                println!(
                    "axis x {:7.1} px  votes {:6}  rows {}..={}",
                    a.x, a.votes, a.y_min, a.y_max
                );
            }
        }
        if let Some(path) = plot {
            // The image on top, the histogram (one column per pixel, two bins each) below.
            let (w, h) = img.dimensions();
            let ph = 120u32;
            let max = s.iter().copied().max().unwrap_or(0).max(1) as u64;
            let out = Image::from_fn(w, h + ph, |x, y| {
                if y < h {
                    return img.get(x, y).unwrap();
                }
                let k = (2 * x) as usize;
                let v = s
                    .get(k)
                    .copied()
                    .unwrap_or(0)
                    .max(s.get(k + 1).copied().unwrap_or(0)) as u64;
                let bar = (v * ph as u64 / max) as u32;
                if h + ph - 1 - y < bar {
                    255
                } else {
                    0
                }
            })?;
            out.save(&path)?;
        }
        eprintln!("{} axes in {:.2} ms", axes.len(), ms(dt));
        Ok(())
    }
}
