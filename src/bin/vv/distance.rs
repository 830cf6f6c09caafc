//! `vv distance`: the distance family (exact Euclidean, chamfer, IVVI emphasis).

use crate::args::{image_command, BackendArg, EdgeArgs};
use clap::Args;
use std::path::PathBuf;
use vehicle_vision::{Image, Result};

#[derive(Args)]
pub struct DistanceArgs {
    #[command(flatten)]
    edge_args: EdgeArgs,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Write the emphasis 255 (1 - sqrt(D / DMAX)) for distances D < DMAX px instead.
    #[arg(long)]
    lut_dmax: Option<u32>,
    /// Use the 3-4 chamfer distance (written as chamfer / 3, about pixels) instead.
    #[arg(long)]
    chamfer: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl DistanceArgs {
    pub fn run(self) -> Result<()> {
        let DistanceArgs {
            edge_args,
            output,
            lut_dmax,
            chamfer,
            backend,
        } = self;

        let img = Image::<u8>::open(&edge_args.input)?;
        // The edge map and the transform in one submission; only the result comes back.
        image_command(&backend, &img, &output, "distance transform", |ctx, img| {
            if chamfer {
                let c = ctx.run::<u8, u32>(img, |r, i| {
                    let e = edge_args.record(r, i)?;
                    r.chamfer_transform(&e)
                })?;
                let px = c
                    .as_slice()
                    .iter()
                    .map(|&v| (v / 3).min(255) as u8)
                    .collect();
                return Image::from_vec(c.width(), c.height(), px);
            }
            match lut_dmax {
                Some(d) => {
                    let lut = vehicle_vision::distance::DistanceLut::new(d)?;
                    ctx.run::<u8, u8>(img, |r, i| {
                        let e = edge_args.record(r, i)?;
                        let d2 = r.distance_transform(&e)?;
                        r.distance_emphasis(&d2, &lut)
                    })
                }
                None => {
                    let d2 = ctx.run::<u8, u32>(img, |r, i| {
                        let e = edge_args.record(r, i)?;
                        r.distance_transform(&e)
                    })?;
                    let px = d2
                        .as_slice()
                        .iter()
                        .map(|&v| vehicle_vision::filter::isqrt(v).min(255) as u8)
                        .collect();
                    Image::from_vec(d2.width(), d2.height(), px)
                }
            }
        })
    }
}
