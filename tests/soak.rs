//! A CI-sized soak on lavapipe and on the CPU reference: 2,000 frames through the PISALA
//! detector's stream, 40 StereoBM pairs and 1,000 small edge fields (Sobel, distance
//! transform, snake field; lavapipe's leak of about 0.16 MB a dispatch grew this run by 73%
//! before the shaders hid their loop bounds from it, see `bench::dispatch`) and 2,000
//! openings of images of random sizes (the pool kept one buffer a size and grew its live
//! buffers by 415% here before sizes were rounded to classes), with resident
//! memory and live device buffers flat within 10% after the warm-up (the first 10% of the
//! samples). The long runs (100,000 frames, 10,000 pairs, 10,000 pedestrian frames) are
//! `examples/soak.rs`. One test in this binary, so no other test's memory is in the samples.

mod common;

use vehicle_vision::bench::soak;

fn frames() -> u64 {
    std::env::var("VV_SOAK_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000)
}

#[test]
fn memory_and_device_buffers_stay_flat_over_a_long_run() {
    let n = frames();
    // Lavapipe (Vulkan) and the CPU reference, as the issue asks; GL shares lavapipe's
    // llvmpipe and would double the time.
    let contexts = common::all_contexts()
        .into_iter()
        .filter(|c| c.backend() != vehicle_vision::Backend::Gl);
    for ctx in contexts {
        for (run, samples) in [
            ("pisala", soak::pisala(ctx, n, n / 40, |_| {}).unwrap()),
            (
                "stereo",
                soak::stereo_pairs(ctx, n / 50, 1, |_| {}).unwrap(),
            ),
            (
                "edge fields",
                soak::edge_fields(ctx, n / 2, n / 40, |_| {}).unwrap(),
            ),
            (
                "varied sizes",
                soak::varied_sizes(ctx, n, n / 40, |_| {}).unwrap(),
            ),
        ] {
            let (rss, buffers) = soak::growth(&samples, 0.1);
            let (first, last) = (samples[1], *samples.last().unwrap());
            eprintln!(
                "soak {run} on {}: RSS {:.1} -> {:.1} MiB ({:+.1}% max after warm-up), buffers {} -> {} ({:+.1}%)",
                ctx.adapter_info(),
                first.rss_bytes as f64 / 1048576.0,
                last.rss_bytes as f64 / 1048576.0,
                100.0 * rss,
                first.objects.buffers,
                last.objects.buffers,
                100.0 * buffers
            );
            assert!(
                rss <= 0.10,
                "{run} on {}: RSS grew {:.1}%",
                ctx.backend(),
                100.0 * rss
            );
            assert!(
                buffers <= 0.10,
                "{run} on {}: live device buffers grew {:.1}%",
                ctx.backend(),
                100.0 * buffers
            );
            if ctx.is_gpu() {
                assert!(
                    last.objects.buffers > 0,
                    "the device's counters are not read"
                );
            }
        }
    }
}
