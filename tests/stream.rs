//! The streaming API: the same results as one batch, bounded batches, and a stream that
//! survives bad frames and a lost device.

mod common;

use common::all_contexts;
use vehicle_vision::pipelines::pisala::rig::{self, Board, Suite};
use vehicle_vision::pipelines::pisala::{eval, LineDetection, LineDetector};
use vehicle_vision::stream::{default_batch, StreamOptions};
use vehicle_vision::{Backend, Context, Error, Image, Result};

fn rig_frames(n: usize) -> (rig::Rig, Vec<Image<u8>>) {
    let r = rig::Rig::new(Suite::Clutter, Board::Grey, 5);
    let frames = rig::experiments()
        .iter()
        .step_by(5)
        .take(n)
        .map(|e| r.frame(e).image)
        .collect();
    (r, frames)
}

#[test]
fn a_stream_gives_what_one_batch_gives_for_any_batch_size() {
    let (r, frames) = rig_frames(11);
    let params = eval::detector_params(Suite::Clutter, &rig::Geometry::LOW);
    let refs: Vec<&Image<u8>> = frames.iter().collect();
    for ctx in all_contexts() {
        let det = LineDetector::new(ctx, &r.calibrated_camera(), params).unwrap();
        let want = det.detect_batch(&refs).unwrap();
        for batch in [Some(1), Some(3), Some(11), Some(40), None] {
            let s = det.stream(frames.iter().cloned().map(Ok), StreamOptions { batch });
            assert_eq!(s.batch(), batch.unwrap_or(default_batch(ctx, 176 * 144)));
            let got: Vec<LineDetection> = s.collect::<Result<_>>().unwrap();
            assert_eq!(got, want, "batch {batch:?} on {}", ctx.backend());
        }
    }
}

#[test]
fn bad_frames_give_their_own_error_and_the_stream_goes_on() {
    let (r, frames) = rig_frames(6);
    let ctx = Context::cpu();
    let det = LineDetector::new(&ctx, &r.calibrated_camera(), Default::default()).unwrap();
    let want: Vec<LineDetection> = frames.iter().map(|f| det.detect(f).unwrap()).collect();
    let small = Image::<u8>::filled(88, 72, 128).unwrap();
    let input: Vec<Result<Image<u8>>> = vec![
        Ok(frames[0].clone()),
        Ok(frames[1].clone()),
        Err(Error::Io("frame 2: unreadable".into())),
        Ok(small),
        Ok(frames[2].clone()),
        Ok(frames[3].clone()),
    ];
    let got: Vec<Result<LineDetection>> = det
        .stream(input, StreamOptions { batch: Some(2) })
        .collect();
    assert_eq!(got.len(), 6);
    assert_eq!(got[0].as_ref().unwrap(), &want[0]);
    assert_eq!(got[1].as_ref().unwrap(), &want[1]);
    assert_eq!(got[2], Err(Error::Io("frame 2: unreadable".into())));
    match &got[3] {
        Err(Error::InvalidInput { arg, reason }) => {
            assert_eq!(*arg, "frames");
            assert!(reason.contains("frame 3 is 88x72"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(got[4].as_ref().unwrap(), &want[2]);
    assert_eq!(got[5].as_ref().unwrap(), &want[3]);
    // A batch of 0 frames is refused, once.
    let bad: Vec<_> = det
        .stream(
            frames.iter().cloned().map(Ok),
            StreamOptions { batch: Some(0) },
        )
        .collect();
    assert!(
        matches!(&bad[..], [Err(Error::InvalidInput { arg: "batch", .. })]),
        "{bad:?}"
    );
    // No frame: no result.
    assert_eq!(det.stream(Vec::new(), StreamOptions::default()).count(), 0);
}

#[test]
fn frames_are_pulled_at_most_two_batches_ahead() {
    let (r, frames) = rig_frames(3);
    let ctx = Context::cpu();
    let det = LineDetector::new(&ctx, &r.calibrated_camera(), Default::default()).unwrap();
    let endless = frames.into_iter().cycle().map(Ok);
    let mut s = det.stream(endless, StreamOptions { batch: Some(4) });
    for i in 0..25 {
        assert!(s.next().unwrap().is_ok());
        let pulled = s.frames_pulled();
        assert!(
            pulled <= i + 1 + 2 * 4,
            "{pulled} frames pulled for {} results",
            i + 1
        );
    }
}

#[test]
fn a_lost_device_mid_stream_gives_device_lost_and_no_hang() {
    let Ok(ctx) = Context::new(Backend::Vulkan) else {
        eprintln!("no Vulkan adapter: skipped");
        return;
    };
    let (r, frames) = rig_frames(4);
    let det = LineDetector::new(&ctx, &r.calibrated_camera(), Default::default()).unwrap();
    let n = std::cell::Cell::new(0usize);
    let input = frames.iter().cycle().take(12).map(|f| {
        n.set(n.get() + 1);
        if n.get() == 5 {
            ctx.destroy_device();
        }
        Ok(f.clone())
    });
    let got: Vec<Result<LineDetection>> = det
        .stream(input, StreamOptions { batch: Some(2) })
        .collect();
    assert_eq!(got.len(), 12);
    // Batches 0 and 1 were submitted before the loss; from frame 4 on, every frame fails.
    assert!(got[..2].iter().all(|g| g.is_ok()), "{:?}", &got[..2]);
    for g in &got[4..] {
        assert!(matches!(g, Err(Error::DeviceLost(_))), "{g:?}");
    }
}
