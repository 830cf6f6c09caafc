//! Backend selection and the context API.

mod common;

use vehicle_vision::{
    auto_accepts, auto_choice, software_gpu_allowed, AdapterInfo, Backend, Context, DeviceKind,
    Error,
};

#[test]
fn backend_names_parse() {
    for b in [
        Backend::Auto,
        Backend::Vulkan,
        Backend::Gl,
        Backend::Metal,
        Backend::Dx12,
        Backend::Cpu,
    ] {
        assert_eq!(b.to_string().parse::<Backend>().unwrap(), b);
    }
    assert!(matches!(
        "cuda".parse::<Backend>(),
        Err(Error::InvalidInput { arg: "backend", .. })
    ));
}

#[test]
fn cpu_context_is_the_reference() {
    let ctx = Context::new(Backend::Cpu).unwrap();
    assert!(!ctx.is_gpu());
    assert_eq!(ctx.backend(), Backend::Cpu);
    assert_eq!(ctx.adapter_info().kind, DeviceKind::CpuReference);
}

fn adapter(name: &str, backend: Backend, kind: DeviceKind) -> AdapterInfo {
    AdapterInfo {
        name: name.into(),
        backend,
        kind,
        driver: String::new(),
        driver_info: String::new(),
    }
}

#[test]
fn auto_takes_hardware_else_the_cpu_reference() {
    let cpu = adapter(
        "vehicle-vision CPU reference",
        Backend::Cpu,
        DeviceKind::CpuReference,
    );
    let lvp = adapter("llvmpipe", Backend::Vulkan, DeviceKind::SoftwareGpu);
    let gl = adapter("llvmpipe", Backend::Gl, DeviceKind::SoftwareGpu);
    let hw = adapter("NVIDIA H100", Backend::Vulkan, DeviceKind::DiscreteGpu);
    let igpu = adapter("Intel UHD", Backend::Gl, DeviceKind::IntegratedGpu);
    // Only software GPUs: the CPU reference, unless they are allowed.
    let soft = [lvp.clone(), gl.clone(), cpu.clone()];
    assert_eq!(auto_choice(&soft, false), None);
    assert_eq!(auto_choice(&soft, true), Some(0));
    // A hardware GPU wins wherever it is ranked; the CPU entry is never "chosen".
    assert_eq!(
        auto_choice(&[hw.clone(), lvp.clone(), cpu.clone()], false),
        Some(0)
    );
    assert_eq!(auto_choice(&[lvp, igpu, cpu.clone()], false), Some(1));
    assert_eq!(auto_choice(&[cpu], true), None);
    assert!(auto_accepts(&hw, false) && !auto_accepts(&gl, false) && auto_accepts(&gl, true));
}

#[test]
fn auto_never_fails_and_follows_the_policy() {
    let ctx = Context::new(Backend::Auto).unwrap();
    let listed = Context::adapters(Backend::Auto);
    assert_eq!(listed.last().unwrap().kind, DeviceKind::CpuReference);
    match auto_choice(&listed, software_gpu_allowed()) {
        Some(i) => assert_eq!(
            &listed[i],
            ctx.adapter_info(),
            "Auto takes the first it accepts"
        ),
        None => assert_eq!(
            ctx.adapter_info().kind,
            DeviceKind::CpuReference,
            "only software GPUs ({listed:?}): Auto must run on the CPU reference"
        ),
    }
    // Named backends still reach a software GPU (the GPU tests run on lavapipe so).
    if common::env_flag("VV_REQUIRE_GPU") {
        assert!(Context::new(Backend::Vulkan).unwrap().is_gpu());
    }
}

#[test]
fn explicit_backends_report_their_adapter() {
    for ctx in common::gpu_contexts() {
        let info = ctx.adapter_info();
        assert!(ctx.is_gpu());
        assert!(
            matches!(info.backend, Backend::Vulkan | Backend::Gl),
            "{info}"
        );
        assert!(!info.name.is_empty());
        assert!(ctx.max_buffer_bytes() >= 1 << 20);
    }
}

#[test]
fn a_lost_device_gives_device_lost() {
    let Ok(ctx) = Context::new(Backend::Vulkan) else {
        eprintln!("no Vulkan adapter: skipped");
        return;
    };
    let img = vehicle_vision::Image::<u8>::filled(8, 8, 1).unwrap();
    let se = vehicle_vision::morphology::StructuringElement::rect(3, 3);
    assert!(vehicle_vision::morphology::erode(&ctx, &img, se, 1).is_ok());
    ctx.destroy_device();
    let err = vehicle_vision::morphology::erode(&ctx, &img, se, 1).unwrap_err();
    assert!(matches!(err, Error::DeviceLost(_)), "{err}");
}

#[test]
fn image_buffers_are_reused_and_reuse_changes_no_result() {
    use vehicle_vision::morphology::StructuringElement;
    let Ok(ctx) = Context::new(Backend::Vulkan) else {
        eprintln!("no Vulkan adapter: skipped");
        return;
    };
    let mut r = common::rng("pool_reuse");
    let imgs: Vec<_> = (0..4)
        .map(|_| common::random_image_of(&mut r, 61, 37))
        .collect();
    let se = StructuringElement::rect(5, 3);
    let cpu = Context::cpu();
    let want: Vec<_> = imgs
        .iter()
        .map(|i| vehicle_vision::morphology::erode(&cpu, i, se, 2).unwrap())
        .collect();
    assert_eq!(ctx.pooled_bytes(), 0);
    // Several frames in one recorder (buffers freed mid-recording are taken again by the
    // next frame), then again in a second recorder from the pool.
    for round in 0..2 {
        let mut rec = ctx.recorder();
        let mut rbs = Vec::new();
        for img in &imgs {
            let d = rec.upload(img).unwrap();
            let e = rec.erode(&d, se, 2).unwrap();
            rbs.push(rec.readback::<u8>(&e).unwrap());
        }
        rec.submit().unwrap();
        for (i, rb) in rbs.into_iter().enumerate() {
            assert_eq!(rb.wait().unwrap(), want[i], "round {round}, image {i}");
        }
        assert!(
            ctx.pooled_bytes() > 0,
            "round {round}: nothing went back to the pool"
        );
    }
}

/// A fresh context of each GPU backend the machine has (not the shared ones of `common`:
/// these tests destroy or drop theirs).
fn fresh_gpu_contexts() -> Vec<Context> {
    common::gpu_contexts()
        .iter()
        .filter_map(|c| Context::new(c.backend()).ok())
        .collect()
}

#[test]
fn after_a_lost_device_every_call_fails_and_a_new_context_works() {
    use vehicle_vision::morphology::{erode, StructuringElement};
    let img = vehicle_vision::Image::<u8>::from_fn(33, 21, |x, y| (x * 7 + y) as u8).unwrap();
    let se = StructuringElement::rect(3, 3);
    let want = erode(&Context::cpu(), &img, se, 1).unwrap();
    for ctx in fresh_gpu_contexts() {
        let backend = ctx.backend();
        // A readback recorded and submitted before the loss, waited on after it.
        let mut rec = ctx.recorder();
        let d = rec.upload(&img).unwrap();
        let e = rec.erode(&d, se, 1).unwrap();
        let rb = rec.readback::<u8>(&e).unwrap();
        rec.submit().unwrap();
        ctx.destroy_device();
        match rb.wait() {
            Ok(got) => assert_eq!(got, want, "{backend}"),
            Err(e) => assert!(matches!(e, Error::DeviceLost(_)), "{backend}: {e}"),
        }
        for _ in 0..3 {
            let err = erode(&ctx, &img, se, 1).unwrap_err();
            assert!(matches!(err, Error::DeviceLost(_)), "{backend}: {err}");
            let mut rec = ctx.recorder();
            assert!(
                rec.upload(&img).is_err() || rec.submit().is_err(),
                "{backend}"
            );
        }
        drop(ctx);
        let again = Context::new(backend).unwrap();
        assert_eq!(erode(&again, &img, se, 1).unwrap(), want, "{backend}");
    }
}

#[test]
fn readbacks_outlive_their_context_and_cross_threads() {
    use vehicle_vision::morphology::StructuringElement;
    let img =
        vehicle_vision::Image::<u8>::from_fn(47, 29, |x, y| ((x * 5) ^ (y * 3)) as u8).unwrap();
    let se = StructuringElement::rect(5, 3);
    let want = vehicle_vision::morphology::dilate(&Context::cpu(), &img, se, 2).unwrap();
    for ctx in fresh_gpu_contexts().into_iter().chain([Context::cpu()]) {
        let name = ctx.adapter_info().to_string();
        let mut rec = ctx.recorder();
        let d = rec.upload(&img).unwrap();
        let e = rec.dilate(&d, se, 2).unwrap();
        let (a, b) = (
            rec.readback::<u8>(&e).unwrap(),
            rec.readback::<u8>(&e).unwrap(),
        );
        rec.submit().unwrap();
        // One waited on another thread, the other after the context is gone.
        let got = std::thread::spawn(move || a.wait())
            .join()
            .unwrap()
            .unwrap();
        assert_eq!(got, want, "{name}: waited on another thread");
        drop(ctx);
        assert_eq!(
            b.wait().unwrap(),
            want,
            "{name}: waited after the context was dropped"
        );
    }
}

#[test]
fn recorders_dropped_unsubmitted_leave_nothing_behind() {
    use vehicle_vision::morphology::StructuringElement;
    let img = vehicle_vision::Image::<u8>::from_fn(64, 40, |x, y| (x ^ y) as u8).unwrap();
    let se = StructuringElement::rect(3, 3);
    for ctx in fresh_gpu_contexts() {
        let round = |n: usize| {
            for _ in 0..n {
                let mut rec = ctx.recorder();
                let d = rec.upload(&img).unwrap();
                let e = rec.erode(&d, se, 1).unwrap();
                let rb = rec.readback::<u8>(&e).unwrap();
                // Waiting before the submission is an error, then all is dropped unsubmitted.
                assert!(matches!(
                    rb.wait(),
                    Err(Error::InvalidInput {
                        arg: "readback",
                        ..
                    })
                ));
            }
            ctx.wait_idle().unwrap();
            ctx.device_objects()
        };
        let warm = round(3);
        let after = round(30);
        assert!(
            warm.buffers > 0,
            "{}: counters not read",
            ctx.adapter_info()
        );
        // Buffers exactly; wgpu keeps finished command encoders for reuse, and whether the
        // queue's last one is back in that pool when the next is taken depends on timing
        // (seen under load: 4, then 5), so encoders may differ by one, not grow with the
        // count (a leak was one a recorder: 30 more).
        assert!(
            (after.buffers, after.buffer_bytes) == (warm.buffers, warm.buffer_bytes)
                && after.command_encoders <= warm.command_encoders + 1,
            "{}: {warm:?} after 3 dropped recorders, {after:?} after 30 more",
            ctx.adapter_info()
        );
    }
}

#[test]
fn several_contexts_run_at_once_from_their_own_threads() {
    use vehicle_vision::filter::gaussian_blur;
    let img = vehicle_vision::Image::<u8>::from_fn(120, 77, |x, y| (x * 3 + y * 11) as u8).unwrap();
    let want = gaussian_blur(&Context::cpu(), &img, 5, 1.2).unwrap();
    // Two contexts of each backend and two CPU ones, each on its own thread, each thread
    // running its context 10 times.
    let mut ctxs: Vec<Context> = fresh_gpu_contexts();
    ctxs.extend(fresh_gpu_contexts());
    ctxs.push(Context::cpu());
    ctxs.push(Context::with_threads(Backend::Cpu, 3).unwrap());
    std::thread::scope(|s| {
        let handles: Vec<_> = ctxs
            .iter()
            .map(|ctx| {
                let (img, want) = (&img, &want);
                s.spawn(move || {
                    for i in 0..10 {
                        let got = gaussian_blur(ctx, img, 5, 1.2).unwrap();
                        assert_eq!(&got, want, "{} run {i}", ctx.adapter_info());
                    }
                })
            })
            .collect();
        for h in handles {
            h.join().unwrap();
        }
    });
}

#[test]
fn an_allocation_over_the_device_limit_fails_cleanly_and_the_context_goes_on() {
    use vehicle_vision::morphology::{erode, StructuringElement};
    let se = StructuringElement::rect(3, 3);
    let small = vehicle_vision::Image::<u8>::from_fn(40, 30, |x, y| (x * 9 + y) as u8).unwrap();
    let want = erode(&Context::cpu(), &small, se, 1).unwrap();
    for ctx in fresh_gpu_contexts() {
        let limit = ctx.max_buffer_bytes();
        let side = ((limit as f64).sqrt() as u32 + 64).min(vehicle_vision::MAX_SIDE);
        if (side as u64) * (side as u64) <= limit {
            eprintln!("{}: no image exceeds {limit} bytes", ctx.adapter_info());
            continue;
        }
        assert_eq!(erode(&ctx, &small, se, 1).unwrap(), want);
        ctx.wait_idle().unwrap();
        let before = ctx.device_objects();
        let big = vehicle_vision::Image::<u8>::new(side, side).unwrap();
        let err = erode(&ctx, &big, se, 1).unwrap_err();
        assert!(
            matches!(err, Error::TooLarge { .. } | Error::OutOfMemory(_)),
            "{}: {err}",
            ctx.adapter_info()
        );
        drop(big);
        ctx.wait_idle().unwrap();
        let after = ctx.device_objects();
        assert_eq!(
            (after.buffers, after.buffer_bytes),
            (before.buffers, before.buffer_bytes),
            "{}: the refused allocation left something behind",
            ctx.adapter_info()
        );
        assert_eq!(
            erode(&ctx, &small, se, 1).unwrap(),
            want,
            "{}",
            ctx.adapter_info()
        );
    }
}

/// The child half of
/// [`allocating_until_the_device_fails_gives_out_of_memory_and_the_context_goes_on`]: in its
/// own process, on `backend`, with the address space capped `headroom` bytes above what the
/// context already maps (lavapipe's device memory is host memory: the cap makes its
/// allocations fail as a full device would, without waking the kernel's OOM killer).
#[cfg(target_os = "linux")]
fn allocate_until_failure(backend: Backend, headroom: u64) {
    use vehicle_vision::morphology::{erode, StructuringElement};
    let se = StructuringElement::rect(3, 3);
    let small = vehicle_vision::Image::<u8>::from_fn(40, 30, |x, y| (x * 9 + y) as u8).unwrap();
    let want = erode(&Context::cpu(), &small, se, 1).unwrap();
    let ctx = Context::new(backend).unwrap();
    // Shaders compiled and pools warm before the cap.
    assert_eq!(erode(&ctx, &small, se, 1).unwrap(), want);
    let side = 4096u32;
    let src = vehicle_vision::Image::<u8>::from_fn(side, side, |x, y| (x ^ y) as u8).unwrap();
    let src_copy = src.clone();
    let mut rec = ctx.recorder();
    let d = rec.upload(&src).unwrap();
    let first = rec.erode(&d, se, 1).unwrap();
    rec.submit().unwrap();
    drop(first);
    ctx.wait_idle().unwrap();
    let before = ctx.device_objects();
    let vm_kib: u64 = std::fs::read_to_string("/proc/self/status")
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("VmSize:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap();
    let cap = vm_kib * 1024 + headroom;
    let lim = libc::rlimit {
        rlim_cur: cap as libc::rlim_t,
        rlim_max: libc::RLIM_INFINITY,
    };
    // SAFETY: setrlimit reads the struct it is given and changes only this process.
    assert_eq!(unsafe { libc::setrlimit(libc::RLIMIT_AS, &lim) }, 0);
    // Kernel outputs of 16 MiB each, all kept alive, until the device says no.
    let mut kept = Vec::new();
    let err = loop {
        let mut rec = ctx.recorder();
        let out = rec.erode(&d, se, 1).and_then(|o| rec.submit().map(|()| o));
        match out {
            Ok(o) => kept.push(o),
            Err(e) => break e,
        }
        // Twice what the cap holds: past that the allocations cannot all be real.
        assert!(
            (kept.len() as u64) < 2 * (headroom >> 24) + 8,
            "{}: {} images of 16 MiB under a cap {headroom} bytes above the start",
            ctx.adapter_info(),
            kept.len()
        );
    };
    eprintln!(
        "{}: {} images of 16 MiB held, then: {err}",
        ctx.adapter_info(),
        kept.len()
    );
    assert!(
        matches!(err, Error::OutOfMemory(_)),
        "{}: {err}",
        ctx.adapter_info()
    );
    drop(kept);
    ctx.wait_idle().unwrap();
    // Nothing outside the pool was left behind: the buffers (and, where the backend counts
    // them, their bytes) that are not free in the pool are those alive before. (The pool
    // may have destroyed older free buffers to keep the freed images.)
    let after = ctx.device_objects();
    let outside = |o: &vehicle_vision::DeviceObjects| {
        (
            o.buffers - o.pooled_buffers,
            o.buffer_bytes
                .saturating_sub(o.pooled_bytes * u64::from(o.buffer_bytes > 0)),
        )
    };
    assert_eq!(
        outside(&after),
        outside(&before),
        "{}: device memory left behind ({before:?} -> {after:?})",
        ctx.adapter_info()
    );
    assert!(
        after.pooled_bytes >= before.pooled_bytes,
        "{}: the freed images went to the pool ({before:?} -> {after:?})",
        ctx.adapter_info()
    );
    // Still usable, with the cap still in force, for smaller work and for the big image.
    assert_eq!(erode(&ctx, &small, se, 1).unwrap(), want);
    let mut rec = ctx.recorder();
    let again = rec.erode(&d, se, 1).unwrap();
    let rb = rec.readback::<u8>(&again).unwrap();
    rec.submit().unwrap();
    assert_eq!(
        rb.wait().unwrap(),
        erode(&Context::cpu(), &src, se, 1).unwrap()
    );
    assert_eq!(src, src_copy, "the input was written to");
}

/// Device out of memory (the "allocate until it fails"): in a child process whose
/// address space is capped 384 MiB above the context's, kernel outputs are kept until an
/// allocation fails. The failure is `Error::OutOfMemory` (no panic, no lost device), nothing
/// is left on the device once the images are dropped, and the context still runs kernels.
#[cfg(target_os = "linux")]
#[test]
fn allocating_until_the_device_fails_gives_out_of_memory_and_the_context_goes_on() {
    const NAME: &str =
        "allocating_until_the_device_fails_gives_out_of_memory_and_the_context_goes_on";
    if let Ok(b) = std::env::var("VV_OOM_CHILD") {
        allocate_until_failure(b.parse().unwrap(), 384 << 20);
        return;
    }
    for ctx in common::gpu_contexts() {
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", NAME, "--nocapture", "--test-threads", "1"])
            .env("VV_OOM_CHILD", ctx.backend().to_string())
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&out.stderr);
        eprintln!("{log}");
        assert!(
            out.status.success(),
            "{}: the child failed ({}):\n{log}",
            ctx.adapter_info(),
            out.status
        );
    }
}

/// wgpu's GL backend panics ("Could not lock adapter context") when a thread waits over 6 s
/// for its GL context lock, and on llvmpipe a submission runs its kernels inside that lock:
/// in CI a GTSDB frame on GL beside other tests on the same context tripped it. One thread
/// runs a submission of several seconds (a `VV_LONG_SUBMIT_TEMPLATE`-px square template,
/// default 36, matched over a 1024x768 image by direct sums: about 8 s on llvmpipe GL)
/// while another keeps running small kernels on the same context; both must finish, with
/// the CPU reference's results.
#[test]
fn a_long_submission_does_not_stop_other_threads_on_the_same_context() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use vehicle_vision::correlation::{match_template, Method};
    use vehicle_vision::morphology::{erode, StructuringElement};
    let side: u32 = std::env::var("VV_LONG_SUBMIT_TEMPLATE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(36);
    let se = StructuringElement::rect(3, 3);
    let img = vehicle_vision::Image::<u8>::from_fn(1024, 768, |x, y| {
        ((x * 7919 + y * 104_729) % 251) as u8
    })
    .unwrap();
    let templ =
        vehicle_vision::Image::<u8>::from_fn(side, side, |x, y| (x * 5 + y * 3) as u8).unwrap();
    let small = vehicle_vision::Image::<u8>::from_fn(64, 48, |x, y| (x ^ (y * 3)) as u8).unwrap();
    let cpu = Context::cpu();
    let t0 = std::time::Instant::now();
    let want_big = match_template(&cpu, &img, &templ, Method::SqDiff, None).unwrap();
    eprintln!("CPU reference: {:.1} s", t0.elapsed().as_secs_f64());
    let want_small = erode(&cpu, &small, se, 2).unwrap();
    for ctx in common::gpu_contexts()
        .iter()
        .filter(|c| c.backend() == Backend::Gl)
    {
        // Shaders compiled first, so the long call is the submission itself.
        assert_eq!(erode(ctx, &small, se, 2).unwrap(), want_small);
        let tiny = vehicle_vision::Image::<u8>::new(8, 8).unwrap();
        match_template(ctx, &small, &tiny, Method::SqDiff, None).unwrap();
        let done = AtomicBool::new(false);
        let start = std::time::Instant::now();
        let small_runs = std::thread::scope(|s| {
            let long = s.spawn(|| {
                let got = match_template(ctx, &img, &templ, Method::SqDiff, None);
                done.store(true, Ordering::Release);
                got
            });
            let mut n = 0;
            while !done.load(Ordering::Acquire) {
                assert_eq!(erode(ctx, &small, se, 2).unwrap(), want_small);
                n += 1;
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            assert!(long.join().unwrap().unwrap() == want_big);
            n
        });
        eprintln!(
            "{}: a {side}-px template over 1024x768 in {:.1} s, {small_runs} small runs beside",
            ctx.adapter_info(),
            start.elapsed().as_secs_f64()
        );
    }
}
