//! `vv hough` and `vv segments`: the Hough family, on Canny edges or a given edge map.

use crate::args::{context, ms, BackendArg, EdgeArgs, HoughGrid, SubsetArgs};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::{Image, Result};

#[derive(Args)]
pub struct HoughArgs {
    #[command(flatten)]
    edge_args: EdgeArgs,
    #[command(flatten)]
    grid: HoughGrid,
    /// Fewest votes of a line.
    #[arg(long, default_value_t = 100)]
    threshold: u32,
    /// Most lines.
    #[arg(long, default_value_t = 50)]
    max_lines: usize,
    /// NMS half-size, bins.
    #[arg(long, default_value_t = 1)]
    nms_radius: u32,
    #[command(flatten)]
    subset: SubsetArgs,
    /// Print the lines as JSON: [{"rho", "theta", "votes"}], theta in radians.
    #[arg(long)]
    json: bool,
    /// Write the accumulator (scaled to 0..255) as a PNG.
    #[arg(long)]
    accumulator: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

impl HoughArgs {
    pub fn run(self) -> Result<()> {
        let HoughArgs {
            edge_args,
            grid,
            threshold,
            max_lines,
            nms_radius,
            subset,
            json,
            accumulator,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let img = Image::<u8>::open(&edge_args.input)?;
        let params = vehicle_vision::hough::HoughParams {
            nms_radius,
            ..grid.params(threshold, max_lines)
        };
        let subset = subset.subset();
        // Upload, edges, voting, peaks (and the accumulator's readback): one submission.
        let t = Instant::now();
        let mut rec = ctx.recorder();
        let i = rec.upload(&img)?;
        let edge_map = edge_args.record(&mut rec, &i)?;
        let pending = rec.hough_lines(&edge_map, &params, subset.as_ref())?;
        let acc = accumulator
            .is_some()
            .then(|| rec.readback::<u32>(pending.accumulator()))
            .transpose()?;
        rec.submit()?;
        let lines = pending.wait()?;
        let dt = t.elapsed();
        if let (Some(p), Some(acc)) = (accumulator, acc) {
            let acc = acc.wait()?;
            let max = acc.as_slice().iter().copied().max().unwrap_or(0).max(1);
            let data = acc
                .as_slice()
                .iter()
                .map(|&v| (v as u64 * 255 / max as u64) as u8)
                .collect();
            Image::<u8>::from_vec(acc.width(), acc.height(), data)?.save(&p)?;
        }
        if json {
            let v: Vec<serde_json::Value> = lines
                .iter()
                .map(|l| serde_json::json!({"rho": l.rho, "theta": l.theta, "votes": l.votes}))
                .collect();
            println!("{}", serde_json::Value::Array(v));
        } else {
            for l in &lines {
                println!(
                    "rho {:8.1} px  theta {:7.2} deg  votes {}",
                    l.rho,
                    l.theta.to_degrees(),
                    l.votes
                );
            }
        }
        eprintln!("{} lines in {:.2} ms", lines.len(), ms(dt));
        Ok(())
    }
}

#[derive(Args)]
pub struct SegmentsArgs {
    #[command(flatten)]
    edge_args: EdgeArgs,
    #[command(flatten)]
    grid: HoughGrid,
    /// Fewest votes of a line.
    #[arg(long, default_value_t = 50)]
    threshold: u32,
    /// Most lines walked.
    #[arg(long, default_value_t = 50)]
    max_lines: usize,
    /// Shortest segment, px.
    #[arg(long, default_value_t = 30)]
    min_line_length: u32,
    /// Longest gap inside a segment, px.
    #[arg(long, default_value_t = 5)]
    max_line_gap: u32,
    #[command(flatten)]
    subset: SubsetArgs,
    /// Print the segments as JSON: [{"x1", "y1", "x2", "y2", "votes"}].
    #[arg(long)]
    json: bool,
    /// Draw the segments in red over the image.
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

impl SegmentsArgs {
    pub fn run(self) -> Result<()> {
        let SegmentsArgs {
            edge_args,
            grid,
            threshold,
            max_lines,
            min_line_length,
            max_line_gap,
            subset,
            json,
            draw,
            backend,
        } = self;

        use vehicle_vision::hough::SegmentParams;
        let ctx = context(&backend)?;
        let rgb = Image::<[u8; 3]>::open_rgb(&edge_args.input)?;
        let img = Image::<u8>::open(&edge_args.input)?;
        let sp = SegmentParams::new(
            grid.params(threshold, max_lines),
            min_line_length,
            max_line_gap,
        );
        let subset = subset.subset();
        // Upload, edges, voting, peaks and the walk of every peak: one submission.
        let t = Instant::now();
        let mut rec = ctx.recorder();
        let i = rec.upload(&img)?;
        let edge_map = edge_args.record(&mut rec, &i)?;
        let pending = rec.hough_segments(&edge_map, &sp, subset.as_ref())?;
        rec.submit()?;
        let segs = pending.wait()?;
        let dt = t.elapsed();
        if json {
            let v: Vec<serde_json::Value> = segs
                    .iter()
                    .map(|s| serde_json::json!({"x1": s.x1, "y1": s.y1, "x2": s.x2, "y2": s.y2, "votes": s.votes}))
                    .collect();
            println!("{}", serde_json::Value::Array(v));
        } else {
            for s in &segs {
                println!(
                    "({}, {}) - ({}, {})  votes {}",
                    s.x1, s.y1, s.x2, s.y2, s.votes
                );
            }
        }
        if let Some(p) = draw {
            let mut out = rgb;
            for s in &segs {
                out.draw_line(
                    (s.x1 as i64, s.y1 as i64),
                    (s.x2 as i64, s.y2 as i64),
                    [255, 0, 0],
                );
            }
            out.save(&p)?;
        }
        eprintln!("{} segments in {:.2} ms", segs.len(), ms(dt));
        Ok(())
    }
}
