//! What one small dispatch of every compute entry point costs on a GPU context: a check for
//! drivers that recompile a shader at dispatch time.
//!
//! Mesa's lavapipe (22.3) inlines the uniforms that bound a shader's loops and compiles the
//! result with LLVM at every dispatch, 3 to 8 ms each, never freeing the variants (a long
//! run grows by about 0.16 MB a dispatch). A kernel it does this to stands out here: a
//! dispatch of one workgroup costs about 0.1 ms on it otherwise. `examples/dispatch_costs.rs`
//! prints the table; the shaders hide such bounds behind `runtime_bound`
//! (`shaders/shared/dispatch.wgsl`).

use crate::{Context, Error, Result};
use std::time::Instant;

/// The cost of one entry point's dispatches.
#[derive(Debug, Clone, PartialEq)]
pub struct DispatchCost {
    /// The kernel family (`shaders/<family>.wgsl`).
    pub family: &'static str,
    /// The entry point.
    pub entry: String,
    /// Median of the timed dispatches, milliseconds (record, submit, wait).
    pub median_ms: f64,
    /// Fastest of them, milliseconds.
    pub min_ms: f64,
}

/// Times `repeats` (at least 3) dispatches of one workgroup of every entry point of every
/// family on `ctx`, each its own submission: the uniform block filled with the word `fill`
/// (small values, 2 to 12, keep every loop short), every storage binding a zeroed 64 KiB
/// buffer. With `vary`, repeat `i` writes `fill + i` into the uniform block first, so that a
/// driver that compiles (and keeps) a variant for each new value of the uniforms stands out
/// too: lavapipe reuses a variant for values it has seen, so with one value only the first
/// dispatch pays. A GPU context only.
pub fn dispatch_costs(
    ctx: &Context,
    fill: u32,
    repeats: usize,
    vary: bool,
) -> Result<Vec<DispatchCost>> {
    let g = ctx
        .gpu()
        .ok_or_else(|| Error::invalid("ctx", "the CPU reference has no dispatches"))?;
    if repeats < 3 {
        return Err(Error::invalid("repeats", "needs at least 3"));
    }
    let device = &g.device;
    let _serial = g.gl_serial();
    let mut out = Vec::new();
    for (family, _) in crate::shaders::SOURCES {
        let src = crate::shaders::source(family)
            .ok_or_else(|| Error::Shader(format!("no shader family `{family}`")))?;
        let module = naga::front::wgsl::parse_str(&src)
            .map_err(|e| Error::Shader(format!("{family}.wgsl: {e}")))?;
        let info = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .map_err(|e| Error::Shader(format!("{family}.wgsl: {e}")))?;
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(family),
            source: wgpu::ShaderSource::Wgsl(src.as_str().into()),
        });
        for (i, ep) in module.entry_points.iter().enumerate() {
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&ep.name),
                layout: None,
                module: &shader,
                entry_point: Some(&ep.name),
                compilation_options: Default::default(),
                cache: None,
            });
            let used = info.get_entry_point(i);
            let mut buffers = Vec::new();
            for (h, var) in module.global_variables.iter() {
                let Some(binding) = &var.binding else {
                    continue;
                };
                if used[h].is_empty() {
                    continue;
                }
                let uniform = matches!(var.space, naga::AddressSpace::Uniform);
                let words = vec![if uniform { fill } else { 0u32 }; 1 << 14];
                let buf = wgpu::util::DeviceExt::create_buffer_init(
                    device,
                    &wgpu::util::BufferInitDescriptor {
                        label: Some("dispatch cost binding"),
                        contents: bytemuck::cast_slice(&words),
                        usage: if uniform {
                            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST
                        } else {
                            wgpu::BufferUsages::STORAGE
                        },
                    },
                );
                buffers.push((binding.binding, buf));
            }
            let entries: Vec<_> = buffers
                .iter()
                .map(|(binding, buf)| wgpu::BindGroupEntry {
                    binding: *binding,
                    resource: buf.as_entire_binding(),
                })
                .collect();
            let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("dispatch cost"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            });
            let mut times = Vec::with_capacity(repeats);
            for i in 0..repeats {
                if vary {
                    let words = vec![fill.wrapping_add(i as u32); 1 << 14];
                    for (_, buf) in buffers
                        .iter()
                        .filter(|(_, b)| b.usage().contains(wgpu::BufferUsages::COPY_DST))
                    {
                        g.queue.write_buffer(buf, 0, bytemuck::cast_slice(&words));
                    }
                }
                let t = Instant::now();
                let mut enc = device.create_command_encoder(&Default::default());
                {
                    let mut pass = enc.begin_compute_pass(&Default::default());
                    pass.set_pipeline(&pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.dispatch_workgroups(1, 1, 1);
                }
                g.queue.submit([enc.finish()]);
                device
                    .poll(wgpu::PollType::wait_indefinitely())
                    .map_err(|e| Error::DeviceLost(e.to_string()))?;
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
            g.check_lost()?;
            times.sort_by(f64::total_cmp);
            out.push(DispatchCost {
                family,
                entry: ep.name.clone(),
                median_ms: times[repeats / 2],
                min_ms: times[0],
            });
        }
    }
    Ok(out)
}
