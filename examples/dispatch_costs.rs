//! Prints what one small dispatch of every compute entry point costs on a GPU backend
//! (see `vehicle_vision::bench::dispatch`), slowest first:
//!
//! ```sh
//! cargo run --release --example dispatch_costs -- vulkan 8
//! ```
//!
//! The arguments: the backend (default `vulkan`), the word the uniforms are filled with
//! (default 8) and `vary` to add the repeat's index to it at each repeat (a driver that
//! compiles a variant for every new uniform value shows only then). On lavapipe a dispatch costs about 0.1 ms; an entry point at several
//! milliseconds is being recompiled at every dispatch.

use vehicle_vision::bench::dispatch::dispatch_costs;
use vehicle_vision::{Backend, Context, Error};

fn main() -> vehicle_vision::Result<()> {
    let mut args = std::env::args().skip(1);
    let backend: Backend = args.next().unwrap_or_else(|| "vulkan".into()).parse()?;
    let fill = match args.next() {
        Some(v) => v
            .parse()
            .map_err(|_| Error::invalid("fill", format!("{v} is not a u32")))?,
        None => 8,
    };
    let ctx = Context::new(backend)?;
    println!("# {}", ctx.adapter_info());
    let vary = args.next().as_deref() == Some("vary");
    let mut costs = dispatch_costs(&ctx, fill, 12, vary)?;
    costs.sort_by(|a, b| b.median_ms.total_cmp(&a.median_ms));
    println!("| entry point | median ms | min ms |\n|---|---:|---:|");
    for c in &costs {
        println!(
            "| {}::{} | {:.2} | {:.2} |",
            c.family, c.entry, c.median_ms, c.min_ms
        );
    }
    Ok(())
}
