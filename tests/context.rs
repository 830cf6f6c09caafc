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
