//! `vv info` and `vv bench`: the adapters, and every family's speed on every backend.

use crate::args::{ms, parse_size, progress, BackendArg};
use clap::Args;
use std::time::Duration;
use vehicle_vision::{bench, Backend, Context, Error, Result};

/// The adapters this machine offers and the one a `--backend` gives.
#[derive(Args)]
pub struct InfoArgs {
    #[command(flatten)]
    backend: BackendArg,
}

impl InfoArgs {
    pub fn run(self) -> Result<()> {
        let backend = self.backend;
        println!("adapters (best first):");
        for a in Context::adapters(Backend::Auto) {
            println!("  {a}");
        }
        let ctx = backend.open()?;
        println!(
            "chosen for --backend {}: {} ({} host threads)",
            backend.backend,
            ctx.adapter_info(),
            ctx.threads()
        );
        Ok(())
    }
}

#[derive(Args)]
pub struct BenchArgs {
    /// Kernel family (default: all).
    #[arg(long)]
    kernel: Option<String>,
    /// Frame sizes, e.g. 640x480,1280x720 (default: 176x144 to 1920x1080).
    #[arg(long, value_delimiter = ',', value_parser = parse_size)]
    sizes: Vec<(u32, u32)>,
    /// Time budget per measurement, milliseconds.
    #[arg(long, default_value_t = 300)]
    budget_ms: u64,
    /// Backends to measure: vulkan, gl, cpu (the CPU reference on all cores), cpu1 (on one
    /// thread).
    #[arg(long, value_delimiter = ',', default_value = "vulkan,gl,cpu1,cpu")]
    backends: Vec<String>,
    /// Measure the host cost of a dispatch instead (chains of 1, 10 and 100 dispatches of a
    /// trivial kernel on 8x8 images, on the GPU backends).
    #[arg(long)]
    dispatch: bool,
}

impl BenchArgs {
    pub fn run(self) -> Result<()> {
        let BenchArgs {
            kernel,
            sizes,
            budget_ms,
            backends,
            dispatch,
        } = self;
        if dispatch {
            return dispatch_table(Duration::from_millis(budget_ms), &backends);
        }
        bench_table(
            kernel.as_deref(),
            &sizes,
            Duration::from_millis(budget_ms),
            &backends,
        )
    }
}

fn bench_table(
    kernel: Option<&str>,
    sizes: &[(u32, u32)],
    budget: Duration,
    names: &[String],
) -> Result<()> {
    if let Some(k) = kernel {
        if !bench::FAMILIES.iter().any(|(f, _)| *f == k) {
            let names: Vec<&str> = bench::FAMILIES.iter().map(|(f, _)| *f).collect();
            return Err(Error::invalid(
                "kernel",
                format!("`{k}` has no bench cases; families: {}", names.join(", ")),
            ));
        }
    }
    let mut backends: Vec<(String, Context)> = Vec::new();
    for name in names {
        let opened = match name.as_str() {
            "vulkan" => Context::new(Backend::Vulkan),
            "gl" => Context::new(Backend::Gl),
            "cpu1" => Context::with_threads(Backend::Cpu, 1),
            "cpu" => continue,
            other => {
                return Err(Error::invalid(
                    "backends",
                    format!("`{other}` is not one of vulkan, gl, cpu1, cpu"),
                ))
            }
        };
        match opened {
            Ok(c) => backends.push((
                if name == "cpu1" {
                    "cpu-ref 1 thread".into()
                } else {
                    name.clone()
                },
                c,
            )),
            Err(e) => eprintln!("{name}: not measured ({e})"),
        }
    }
    // The CPU reference on all cores, last: the ratios are against it.
    let all = Context::cpu();
    backends.push((format!("cpu-ref {} threads", all.threads()), all));
    println!("Adapters:");
    for (n, c) in &backends {
        println!("- {n}: {}", c.adapter_info());
    }
    println!();
    let peer = cfg!(feature = "peers");
    if !peer {
        eprintln!("peer columns need `--features peers` (imageproc)");
    }
    let mut header = String::from("| case | size |");
    let mut rule = String::from("|---|---|");
    for (n, _) in &backends {
        header += &format!(" {n} MPix/s (ms) |");
        rule += "---:|";
    }
    if peer {
        header += " imageproc MPix/s (ms) |";
        rule += "---:|";
    }
    for (n, _) in backends.iter().filter(|(n, _)| !n.ends_with("threads")) {
        header += &format!(" {n} / all threads |");
        rule += "---:|";
    }
    if peer {
        header += " cpu-ref all threads / imageproc |";
        rule += "---:|";
    }
    for (n, _) in backends.iter().filter(|(n, _)| !n.ends_with("threads")) {
        header += &format!(" {n} upload / download ms |");
        rule += "---:|";
    }
    println!("{header}\n{rule}");
    let cell = |px: u64, t: Duration| format!("{:.0} ({:.3})", bench::mpix_per_s(px, t), ms(t));
    let cases: Vec<_> = bench::cases(kernel)
        .into_iter()
        .filter(|c| sizes.is_empty() || sizes.contains(&(c.width, c.height)))
        .collect();
    let bar = progress(cases.len() as u64, "cases");
    for case in &cases {
        bar.inc(1);
        let mut row = format!("| {} | {}x{} |", case.name, case.width, case.height);
        let mut times = Vec::new();
        for (_, ctx) in &backends {
            let t = bench::time_on(ctx, case, budget)?;
            row += &format!(" {} |", cell(case.pixels(), t.kernel));
            times.push(t);
        }
        let cpu_t = times.last().unwrap().kernel;
        #[cfg(feature = "peers")]
        let peer_t = {
            match bench::peers::prepare(&case.op).zip(bench::peers::input(&case.input())) {
                Some((f, g)) => {
                    let t = bench::time_median(budget, || {
                        f(std::hint::black_box(&g));
                        Ok(())
                    })?;
                    row += &format!(" {} |", cell(case.pixels(), t));
                    Some(t)
                }
                None => {
                    row += " n/a |";
                    None
                }
            }
        };
        for t in &times[..times.len() - 1] {
            row += &format!(" {:.2} |", cpu_t.as_secs_f64() / t.kernel.as_secs_f64());
        }
        #[cfg(feature = "peers")]
        match peer_t {
            Some(p) => row += &format!(" {:.2} |", p.as_secs_f64() / cpu_t.as_secs_f64()),
            None => row += " n/a |",
        }
        for t in &times[..times.len() - 1] {
            row += &format!(" {:.3} / {:.3} |", ms(t.upload), ms(t.download));
        }
        bar.suspend(|| println!("{row}"));
    }
    bar.finish_and_clear();
    for case in bench::cases(kernel) {
        if !sizes.is_empty() && !sizes.contains(&(case.width, case.height)) {
            continue;
        }
        if case.build_map()?.is_some() {
            let t = bench::time_median(budget, || case.build_map().map(drop))?;
            println!(
                "\nMap build for {} from {}x{} (host, once per calibration): {:.3} ms",
                case.name,
                case.width,
                case.height,
                ms(t)
            );
        }
    }
    println!(
        "\nMPix/s = frame pixels / median kernel time (record + submit + wait; data on the device). \
         Ratios > 1 mean the first is faster. Single run on one machine; compare within a run."
    );
    Ok(())
}

/// The host cost of a dispatch: chains of `n` saturating subtractions of 8x8 images (the
/// GPU's work is negligible), timed for recording and submitting, and for the whole round
/// trip with one 8x8 readback.
fn dispatch_table(budget: Duration, names: &[String]) -> Result<()> {
    use std::time::Instant;
    use vehicle_vision::Image;
    println!("| backend | chain | record + submit µs/dispatch | round trip µs/dispatch |");
    println!("|---|---:|---:|---:|");
    let a = Image::<u8>::filled(8, 8, 200)?;
    let b = Image::<u8>::filled(8, 8, 1)?;
    for name in names {
        let backend = match name.as_str() {
            "vulkan" => Backend::Vulkan,
            "gl" => Backend::Gl,
            _ => continue,
        };
        let ctx = match Context::new(backend) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("{name}: not measured ({e})");
                continue;
            }
        };
        for n in [1usize, 10, 100] {
            let (mut host, mut total) = (Vec::new(), Vec::new());
            let start = Instant::now();
            while start.elapsed() < budget || host.len() < 5 {
                let t0 = Instant::now();
                let mut rec = ctx.recorder();
                let da = rec.upload(&a)?;
                let db = rec.upload(&b)?;
                let mut x = da;
                for _ in 0..n {
                    x = rec.subtract_saturating(&x, &db)?;
                }
                let rb = rec.readback::<u8>(&x)?;
                rec.submit()?;
                let t1 = Instant::now();
                rb.wait()?;
                host.push(t1 - t0);
                total.push(t0.elapsed());
            }
            let med = |v: &mut Vec<Duration>| {
                v.sort();
                v[v.len() / 2].as_secs_f64() * 1e6 / n as f64
            };
            println!(
                "| {} | {n} | {:.1} | {:.1} |",
                ctx.adapter_info(),
                med(&mut host),
                med(&mut total)
            );
        }
    }
    println!(
        "\nMedians; record + submit includes two 8x8 uploads and one readback request a chain."
    );
    Ok(())
}
