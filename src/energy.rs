//! Vehicle-model energies on the GPU: `shaders/energy.wgsl`, equal to
//! [`vehicle_vision_cpu::energy`] bit for bit. The prefix tables are built on the device
//! once a frame ([`Context::energy_tables`]) and stay there; each generation of a search
//! uploads its population and reads back only the energies (two words an individual).

use crate::buffers::Recorder;
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Error, PixelFormat, Result};
use vehicle_vision_cpu::energy as cpu;
pub use vehicle_vision_cpu::energy::{
    to_f64, EnergyMaps, Individual, Tables, Weights, INVALID_ENERGY,
};

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "energy",
        entry,
    }
}
const COL_U8: Kernel = k("col_prefix_u8");
const COL_U32: Kernel = k("col_prefix_u32");
const ROW: Kernel = k("row_prefix");
const ENERGIES: Kernel = k("energies");
const ROW_WORDS: u32 = 1024;

/// The prefix tables of one frame, on the device (or on the host for the CPU reference).
pub struct DeviceEnergyTables {
    width: u32,
    height: u32,
    words: u64,
    offsets: [u32; 7],
    gpu: Option<wgpu::Buffer>,
    cpu: Option<Tables>,
}

impl DeviceEnergyTables {
    /// `(W, H)` of the frame.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The tables' words (see [`Tables::words`]), read back from the device.
    pub fn words(&self, ctx: &Context) -> Result<Vec<u32>> {
        match (&self.gpu, &self.cpu) {
            (_, Some(t)) => Ok(t.words()),
            (Some(b), None) => {
                // The buffer is a whole number of 1024-word rows.
                let rows = (b.size() / 4 / ROW_WORDS as u64) as u32;
                let img = crate::buffers::DeviceImage::from_buffer(
                    ROW_WORDS,
                    rows,
                    PixelFormat::U32,
                    b.clone(),
                );
                let mut v = ctx.download::<u32>(&img)?.as_slice().to_vec();
                v.truncate(self.words as usize);
                Ok(v)
            }
            (None, None) => unreachable!("tables are built on one side"),
        }
    }

    fn params(&self, count: u32, k: &[i32; 4]) -> [u32; 20] {
        let o = self.offsets;
        [
            self.width,
            self.height,
            0,
            0,
            0,
            count,
            o[0],
            o[1],
            o[2],
            o[3],
            o[4],
            o[5],
            o[6],
            k[0] as u32,
            k[1] as u32,
            k[2] as u32,
            k[3] as u32,
            0,
            0,
            0,
        ]
    }

    /// The energies of `pop` (Q32, [`INVALID_ENERGY`] for individuals outside the model's
    /// bounds), in one submission with one readback.
    pub fn energies(
        &self,
        ctx: &Context,
        pop: &[Individual],
        weights: &Weights,
    ) -> Result<Vec<i64>> {
        if pop.is_empty() {
            return Err(Error::invalid("pop", "the population is empty"));
        }
        let k = weights.to_q16()?;
        if let Some(t) = &self.cpu {
            return Ok(pop.iter().map(|i| t.energy(i, &k)).collect());
        }
        let tab = self
            .gpu
            .as_ref()
            .ok_or_else(|| Error::invalid("tables", "not built"))?;
        let g = ctx
            .gpu()
            .ok_or_else(|| Error::invalid("ctx", "the tables were built on a GPU context"))?;
        let mut rec = ctx.recorder();
        let words: Vec<u32> = pop.iter().flat_map(|i| i.words()).collect();
        let pb = rec.alloc_words("population (words)", words.len() as u64)?;
        g.queue.write_buffer(&pb, 0, bytemuck::cast_slice(&words));
        let n = pop.len() as u64;
        // Two words an individual, in rows of ROW_WORDS (any population size fits).
        let rows = (2 * n).div_ceil(ROW_WORDS as u64);
        let rows = u32::try_from(rows).map_err(|_| Error::TooLarge {
            what: "population (individuals)",
            size: n,
            limit: u32::MAX as u64 / 2,
        })?;
        let out = rec.alloc_image(ROW_WORDS, rows, PixelFormat::U32)?;
        rec.dispatch(
            ENERGIES,
            &self.params(n as u32, &k),
            &[(4, &pb), (5, out.buffer().unwrap()), (6, tab)],
            linear_groups(n),
        )?;
        let rb = rec.readback::<u32>(&out)?;
        rec.submit()?;
        let img = rb.wait()?;
        Ok(img.as_slice()[..2 * n as usize]
            .chunks_exact(2)
            .map(|p| (p[0] as u64 | ((p[1] as u64) << 32)) as i64)
            .collect())
    }
}

impl Context {
    /// Builds the prefix tables of `maps` on this context (one submission on a GPU; the
    /// tables stay on the device).
    pub fn energy_tables(&self, maps: &EnergyMaps) -> Result<DeviceEnergyTables> {
        let (w, h) = maps.check()?;
        let (wl, hl) = (w as u64, h as u64);
        let sizes = [
            (hl + 1) * wl,
            (hl + 1) * wl,
            (hl + 1) * (2 * wl - 1),
            (hl + 1) * (2 * wl - 1),
            hl * (wl + 1),
            hl * (wl + 1),
            (hl + 1) * (wl + 1),
        ];
        let mut offsets = [0u32; 7];
        let mut total = 0u64;
        for (o, s) in offsets.iter_mut().zip(sizes) {
            *o = u32::try_from(total).map_err(|_| Error::TooLarge {
                what: "energy tables (words)",
                size: total,
                limit: u32::MAX as u64,
            })?;
            total += s;
        }
        if !self.is_gpu() {
            return Ok(DeviceEnergyTables {
                width: w,
                height: h,
                words: total,
                offsets,
                gpu: None,
                cpu: Some(Tables::new(maps)?),
            });
        }
        let mut rec = self.recorder();
        let tab = rec.alloc_words(
            "energy tables (words)",
            total.div_ceil(ROW_WORDS as u64) * ROW_WORDS as u64,
        )?;
        let tmp = rec.alloc_words("row sums of the frame (words)", hl * (wl + 1))?;
        let stride = PixelFormat::U8.stride_words(w);
        let p = |src_w: u32, dst: u32| -> [u32; 20] {
            let mut a = [0u32; 20];
            a[0] = w;
            a[1] = h;
            a[2] = stride;
            a[3] = src_w;
            a[4] = dst;
            a
        };
        let up8 = |rec: &mut Recorder<'_>, img| rec.upload::<u8>(img);
        let gv = up8(&mut rec, &maps.gv)?;
        let dv = up8(&mut rec, &maps.dv)?;
        let gh = up8(&mut rec, &maps.gh)?;
        let dh = up8(&mut rec, &maps.dh)?;
        let gray = up8(&mut rec, &maps.gray)?;
        let sv = rec.upload::<u32>(&maps.sv)?;
        let sh = rec.upload::<u32>(&maps.sh)?;
        for (img, o) in [(&gv, offsets[0]), (&dv, offsets[1])] {
            rec.dispatch(
                COL_U8,
                &p(0, o),
                &[(1, img.buffer().unwrap()), (3, &tab)],
                linear_groups(wl),
            )?;
        }
        for (img, o) in [(&sv, offsets[2]), (&sh, offsets[3])] {
            rec.dispatch(
                COL_U32,
                &p(2 * w - 1, o),
                &[(2, img.buffer().unwrap()), (3, &tab)],
                linear_groups(2 * wl - 1),
            )?;
        }
        for (img, o) in [(&gh, offsets[4]), (&dh, offsets[5])] {
            rec.dispatch(
                ROW,
                &p(0, o),
                &[(1, img.buffer().unwrap()), (3, &tab)],
                linear_groups(hl),
            )?;
        }
        rec.dispatch(
            ROW,
            &p(0, 0),
            &[(1, gray.buffer().unwrap()), (3, &tmp)],
            linear_groups(hl),
        )?;
        rec.dispatch(
            COL_U32,
            &p(w + 1, offsets[6]),
            &[(2, &tmp), (3, &tab)],
            linear_groups(wl + 1),
        )?;
        rec.submit()?;
        Ok(DeviceEnergyTables {
            width: w,
            height: h,
            words: total,
            offsets,
            gpu: Some(tab),
            cpu: None,
        })
    }
}

/// The energies of a population over `maps` on `ctx` (tables built, then evaluated).
pub fn energies(
    ctx: &Context,
    maps: &EnergyMaps,
    pop: &[Individual],
    weights: &Weights,
) -> Result<Vec<i64>> {
    if pop.is_empty() {
        return Err(Error::invalid("pop", "the population is empty"));
    }
    weights.to_q16()?;
    if !ctx.is_gpu() {
        return cpu::energies(maps, pop, weights);
    }
    ctx.energy_tables(maps)?.energies(ctx, pop, weights)
}
