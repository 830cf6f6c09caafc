//! The one dispatch helper: pipeline cache, bind groups and uniforms for every kernel.

use crate::context::Gpu;
use crate::{Error, Result};
use wgpu::util::DeviceExt;

/// How many workgroups a dispatch runs.
#[derive(Clone, Copy)]
pub(crate) enum Groups<'a> {
    /// Known on the host.
    Direct([u32; 3]),
    /// Read from the first three words of a buffer written on the GPU.
    Indirect(&'a wgpu::Buffer),
}

/// A compute entry point: `(family, entry)` in `shaders/<family>.wgsl`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct Kernel {
    pub family: &'static str,
    pub entry: &'static str,
}

impl Gpu {
    /// The compiled pipeline of `k`, compiled on first use and cached for the context's life.
    pub(crate) fn pipeline(&self, k: Kernel) -> Result<wgpu::ComputePipeline> {
        if let Some(p) = self.pipelines.lock().unwrap().get(&(k.family, k.entry)) {
            return Ok(p.clone());
        }
        let module = {
            let mut modules = self.modules.lock().unwrap();
            match modules.get(k.family) {
                Some(m) => m.clone(),
                None => {
                    let src = crate::shaders::source(k.family)
                        .ok_or_else(|| Error::Shader(format!("no shader family `{}`", k.family)))?;
                    let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
                    let m = self
                        .device
                        .create_shader_module(wgpu::ShaderModuleDescriptor {
                            label: Some(k.family),
                            source: wgpu::ShaderSource::Wgsl(src.as_str().into()),
                        });
                    if let Some(e) = pollster::block_on(scope.pop()) {
                        return Err(Error::Shader(format!("{}.wgsl: {e}", k.family)));
                    }
                    modules.insert(k.family, m.clone());
                    m
                }
            }
        };
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let p = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(k.entry),
                layout: None,
                module: &module,
                entry_point: Some(k.entry),
                compilation_options: Default::default(),
                cache: None,
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Shader(format!("{}::{}: {e}", k.family, k.entry)));
        }
        self.pipelines
            .lock()
            .unwrap()
            .insert((k.family, k.entry), p.clone());
        Ok(p)
    }

    /// Records one dispatch of `k` into `encoder`: `params` become the uniform at binding 0
    /// (padded to 16 bytes), `bindings` are `(binding, buffer)` storage bindings, `groups` the
    /// workgroup counts. Every binding the entry point uses must be given, no other.
    pub(crate) fn dispatch(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        k: Kernel,
        params: &[u32],
        bindings: &[(u32, &wgpu::Buffer)],
        groups: Groups<'_>,
    ) -> Result<()> {
        if let Groups::Direct(groups) = groups {
            let max = self.limits.max_compute_workgroups_per_dimension;
            if let Some(&g) = groups.iter().find(|&&g| g > max) {
                return Err(Error::TooLarge {
                    what: "workgroups in one dispatch dimension",
                    size: g as u64,
                    limit: max as u64,
                });
            }
            if groups.contains(&0) {
                return Ok(());
            }
        }
        let pipeline = self.pipeline(k)?;
        let mut words = params.to_vec();
        words.resize(params.len().div_ceil(4).max(1) * 4, 0);
        let uniform = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: bytemuck::cast_slice(&words),
                usage: wgpu::BufferUsages::UNIFORM,
            });
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform.as_entire_binding(),
        }];
        entries.extend(bindings.iter().map(|(b, buf)| wgpu::BindGroupEntry {
            binding: *b,
            resource: buf.as_entire_binding(),
        }));
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(k.entry),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Shader(format!("{}::{}: {e}", k.family, k.entry)));
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(k.entry),
            timestamp_writes: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        match groups {
            Groups::Direct(g) => pass.dispatch_workgroups(g[0], g[1], g[2]),
            Groups::Indirect(buf) => pass.dispatch_workgroups_indirect(buf, 0),
        }
        Ok(())
    }
}

/// Workgroups (of 64 invocations) for `invocations`, indexed linearly in the shaders as
/// `gid.x + gid.y * num_workgroups.x * 64`.
pub(crate) fn linear_groups(invocations: u64) -> [u32; 3] {
    let groups = invocations.div_ceil(64).max(1);
    let gx = groups.min(32_768);
    [gx as u32, groups.div_ceil(gx) as u32, 1]
}
