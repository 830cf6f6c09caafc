//! Soak runs: frames through the PISALA detector's stream, stereo pairs through StereoBM and
//! stereo frames through the pedestrian tracker,
//! printing resident memory and live device buffers as CSV as they go, then the growth after
//! warm-up. The issue's long runs:
//!
//! ```sh
//! cargo run --release --example soak -- --backend vulkan --frames 100000 --pairs 10000 --people 10000
//! cargo run --release --example soak -- --backend cpu --frames 100000 --pairs 10000 --people 10000
//! ```

use vehicle_vision::bench::soak::{self, Sample};
use vehicle_vision::{Backend, Context};

fn main() -> vehicle_vision::Result<()> {
    let mut backend = Backend::Auto;
    let (mut frames, mut pairs, mut people, mut every) = (100_000u64, 10_000u64, 10_000u64, 0u64);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &'static str| {
            args.next()
                .ok_or_else(|| vehicle_vision::Error::invalid(name, "needs a value"))
        };
        match a.as_str() {
            "--backend" => backend = value("backend")?.parse()?,
            "--frames" => frames = parse(&value("frames")?, "frames")?,
            "--pairs" => pairs = parse(&value("pairs")?, "pairs")?,
            "--people" => people = parse(&value("people")?, "people")?,
            "--every" => every = parse(&value("every")?, "every")?,
            other => {
                return Err(vehicle_vision::Error::invalid(
                    "argument",
                    format!("{other}: expected --backend, --frames, --pairs, --people or --every"),
                ))
            }
        }
    }
    let ctx = Context::new(backend)?;
    println!("# {}", ctx.adapter_info());
    println!("run,done,rss_mib,buffers,buffer_mib,bind_groups,pooled_mib");
    let print = |run: &str| {
        let run = run.to_string();
        move |s: &Sample| {
            let mib = |b: u64| b as f64 / (1 << 20) as f64;
            println!(
                "{run},{},{:.1},{},{:.1},{},{:.1}",
                s.done,
                mib(s.rss_bytes),
                s.objects.buffers,
                mib(s.objects.buffer_bytes),
                s.objects.bind_groups,
                mib(s.objects.pooled_bytes)
            );
        }
    };
    let step = |n: u64| if every > 0 { every } else { (n / 50).max(1) };
    let t = std::time::Instant::now();
    let a = soak::pisala(&ctx, frames, step(frames), print("pisala"))?;
    let ta = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let b = soak::stereo_pairs(&ctx, pairs, step(pairs), print("stereo"))?;
    let tb = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let c = soak::pedestrians(&ctx, people, step(people), print("pedestrians"))?;
    let tc = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let d = soak::edge_fields(&ctx, frames, step(frames), print("fields"))?;
    let td = t.elapsed().as_secs_f64();
    for (name, n, secs, s) in [
        ("pisala", frames, ta, &a),
        ("stereo", pairs, tb, &b),
        ("pedestrians", people, tc, &c),
        ("fields", frames, td, &d),
    ] {
        let (rss, buf) = soak::growth(s, 0.1);
        println!(
            "# {name}: {n} in {secs:.0} s; after the first 10% of samples RSS grew {:+.1}%, buffers {:+.1}%",
            100.0 * rss,
            100.0 * buf
        );
    }
    Ok(())
}

fn parse(v: &str, arg: &'static str) -> vehicle_vision::Result<u64> {
    v.parse()
        .map_err(|_| vehicle_vision::Error::invalid(arg, format!("{v} is not a count")))
}
