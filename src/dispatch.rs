//! The one dispatch helper: pipeline cache, bind groups and uniforms for every kernel.

use crate::context::Gpu;
use crate::{Error, Result};

/// The uniform parameters of a kernel family's entry points: a `#[repr(C)]`, `Pod` struct
/// whose fields mirror the WGSL `Params` struct of `shaders/<family>.wgsl` by name, order,
/// offset and size (checked against naga's reflection in `tests/shaders.rs`). Made by
/// [`uniform!`].
pub(crate) trait Uniform: bytemuck::Pod {
    /// The struct's layout, as [`crate::shaders::UniformLayout`].
    fn layout() -> crate::shaders::UniformLayout;
}

/// Defines a family's uniform struct: `uniform!("family", Name { field: type, ... })`. The
/// struct is `#[repr(C)]`, `Pod` and `Default` (zeroed), with every field public to the
/// crate.
macro_rules! uniform {
    ($family:literal, $(#[$m:meta])* $name:ident { $($(#[$fm:meta])* $f:ident : $t:ty),* $(,)? }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub(crate) struct $name {
            $($(#[$fm])* pub(crate) $f: $t),*
        }
        impl crate::dispatch::Uniform for $name {
            fn layout() -> crate::shaders::UniformLayout {
                crate::shaders::UniformLayout {
                    family: $family.to_string(),
                    size: std::mem::size_of::<$name>() as u32,
                    fields: vec![$(crate::shaders::UniformField {
                        name: stringify!($f).to_string(),
                        offset: std::mem::offset_of!($name, $f) as u32,
                        size: std::mem::size_of::<$t>() as u32,
                    }),*],
                }
            }
        }
    };
}
pub(crate) use uniform;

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
    /// The compiled pipeline of `k` and its bind group layout, compiled on first use and
    /// cached for the context's life.
    pub(crate) fn pipeline(
        &self,
        k: Kernel,
    ) -> Result<(wgpu::ComputePipeline, wgpu::BindGroupLayout)> {
        if let Some(p) = self.pipelines.lock().unwrap().get(&(k.family, k.entry)) {
            return Ok(p.clone());
        }
        // Compiling takes the GL context: the lock comes before the caches' locks.
        let _g = self.gl_serial();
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
        let entry = (p.clone(), p.get_bind_group_layout(0));
        self.pipelines
            .lock()
            .unwrap()
            .insert((k.family, k.entry), entry.clone());
        Ok(entry)
    }

    /// Records one dispatch of `k` into `encoder`: `params` become the uniform at binding 0
    /// (padded to 16 bytes, a slot of `arena`), `bindings` are `(binding, buffer)` storage
    /// bindings, `groups` the workgroup counts. Every binding the entry point uses must be
    /// given, no other.
    ///
    /// No error scope is opened here: a validation error (a binding that does not match the
    /// shader: a bug, not bad input) reaches the device's error handler and is returned by
    /// the recorder's `submit`, named by the bind group's label (the entry point).
    pub(crate) fn dispatch(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        arena: &mut UniformArena,
        k: Kernel,
        params: &[u8],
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
        let (pipeline, layout) = self.pipeline(k)?;
        let (uniform, offset, size) = arena.push(self, params);
        let mut entries = Vec::with_capacity(bindings.len() + 1);
        entries.push(wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &uniform,
                offset,
                size: Some(size),
            }),
        });
        entries.extend(bindings.iter().map(|(b, buf)| wgpu::BindGroupEntry {
            binding: *b,
            resource: buf.as_entire_binding(),
        }));
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(k.entry),
            layout: &layout,
            entries: &entries,
        });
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

/// The uniforms of one recorder: slots in 64 KiB buffers (aligned as the device asks),
/// filled on the host while recording and written to the device once, by
/// [`UniformArena::flush`] just before the submission, instead of one buffer a dispatch.
#[derive(Default)]
pub(crate) struct UniformArena {
    chunks: Vec<(wgpu::Buffer, Vec<u8>)>,
}

impl UniformArena {
    const CHUNK: u64 = 64 * 1024;

    /// A slot holding `params` (padded to 16 bytes): `(buffer, offset, size)`.
    fn push(&mut self, g: &Gpu, params: &[u8]) -> (wgpu::Buffer, u64, std::num::NonZeroU64) {
        let size = (params.len().div_ceil(16).max(1) * 16) as u64;
        let align = g.limits.min_uniform_buffer_offset_alignment.max(16) as u64;
        let fits =
            |data: &Vec<u8>| (data.len() as u64).next_multiple_of(align) + size <= Self::CHUNK;
        if !self.chunks.last().is_some_and(|(_, d)| fits(d)) {
            let _g = g.gl_serial();
            let buf = g.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params"),
                size: Self::CHUNK.max(size),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.chunks
                .push((buf, Vec::with_capacity(Self::CHUNK as usize)));
        }
        let (buf, data) = self.chunks.last_mut().expect("a chunk");
        let offset = (data.len() as u64).next_multiple_of(align);
        data.resize(offset as usize, 0);
        data.extend_from_slice(params);
        data.resize((offset + size) as usize, 0);
        (
            buf.clone(),
            offset,
            std::num::NonZeroU64::new(size).expect("size >= 16"),
        )
    }

    /// Writes every slot to the device (ordered before the next submission).
    pub(crate) fn flush(&mut self, queue: &wgpu::Queue) {
        for (buf, data) in self.chunks.drain(..) {
            if !data.is_empty() {
                queue.write_buffer(&buf, 0, &data);
            }
        }
    }
}

/// Workgroups (of 64 invocations) for `invocations`, indexed linearly in the shaders as
/// `gid.x + gid.y * num_workgroups.x * 64`.
pub(crate) fn linear_groups(invocations: u64) -> [u32; 3] {
    let groups = invocations.div_ceil(64).max(1);
    let gx = groups.min(32_768);
    [gx as u32, groups.div_ceil(gx) as u32, 1]
}
