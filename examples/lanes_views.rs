//! Writes the bird's-eye view and the lane-mark image of each frame of a TuSimple-format
//! folder, with the camera auto-calibrated on its design half (as `vv lanes eval` does):
//! `cargo run --release --example lanes_views -- DIR OUT`.

use vehicle_vision::pipelines::lanes::eval::{design_camera, grey_frames, load_set};
use vehicle_vision::pipelines::lanes::{LaneDetector, LaneParams};
use vehicle_vision::{Context, Image};

fn main() -> vehicle_vision::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let (dir, out) = match &args[..] {
        [_, d, o] => (std::path::PathBuf::from(d), std::path::PathBuf::from(o)),
        _ => {
            eprintln!("usage: lanes_views DIR OUT");
            std::process::exit(2);
        }
    };
    std::fs::create_dir_all(&out).map_err(|e| vehicle_vision::Error::Io(e.to_string()))?;
    let ctx = Context::cpu();
    let set = load_set(&dir)?;
    let grays = grey_frames(&set)?;
    let refs: Vec<&Image<u8>> = grays.iter().collect();
    let p = LaneParams::default();
    let cam = design_camera(&ctx, &set, &refs, None, &p)?;
    println!("{:?}", cam.pose);
    let det = LaneDetector::new(&ctx, &cam, p)?;
    for (i, g) in grays.iter().enumerate() {
        let (bird, marks) = det.views(g)?;
        bird.save(out.join(format!("{i:02}_bird.png")))?;
        marks.save(out.join(format!("{i:02}_marks.png")))?;
        let lanes = det.detect(g)?;
        for l in &lanes.lines {
            println!(
                "{i}: near {:6.2} far {:6.2} votes {}",
                l.near.x, l.far.x, l.votes
            );
        }
    }
    Ok(())
}
