//! The afternoon baseline a user would write with OpenCV-style steps: grey, Gaussian blur
//! (5 taps), Canny (the same thresholds as the edge branch it is compared with, so that
//! the comparison is of the method, not of a threshold), the Hough segments with every edge
//! pixel voting (threshold 50, segments of at least 40 px with gaps up to 10 px, the
//! `HoughLinesP` settings of most tutorials), and the longest segment as the line. No
//! colour, no merging, no motion.

use super::{BranchResult, Frame, LineSeg, MergedLine};
use crate::hough::{HoughParams, SegmentParams};
use crate::{Context, Result};

/// The baseline's settings.
pub fn params() -> SegmentParams {
    SegmentParams::new(
        HoughParams {
            threshold: 50,
            max_lines: 20,
            ..HoughParams::default()
        },
        40,
        10,
    )
}

/// The baseline's line of one frame (one submission): the longest Hough segment, on Canny
/// edges at `canny = (low, high)`.
pub fn baseline_line(ctx: &Context, frame: &Frame, canny: (f64, f64)) -> Result<BranchResult> {
    crate::image::ensure_not_empty("frame", frame)?;
    let mut rec = ctx.recorder();
    let rgb = rec.upload(frame)?;
    let grey = rec.to_gray(&rgb)?;
    let blur = rec.gaussian_blur(&grey, 5, 0.0)?;
    let edges = rec.canny(&blur, canny.0, canny.1, false)?;
    let pend = rec.hough_segments(&edges, &params(), None)?;
    rec.submit()?;
    let segs = pend.wait()?;
    let mut merged: Vec<MergedLine> = segs
        .iter()
        .map(|s| {
            let seg = LineSeg::from(s);
            MergedLine {
                seg,
                count: 1,
                support: s.votes as f64,
                score: seg.length(),
            }
        })
        .collect();
    merged.sort_by(|a, b| b.score.total_cmp(&a.score));
    Ok(BranchResult {
        best: merged.first().copied(),
        status: merged.is_empty().then(|| "no Hough segment".to_string()),
        segments: segs.len(),
        merged,
    })
}
