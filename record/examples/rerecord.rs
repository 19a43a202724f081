//! Writes a recording's frames again, to measure the writer alone (BENCHMARKS.md, "Watching a
//! run"): `rerecord FILE.mcap [lz4|zstd|none]` prints the messages, payload bytes and file
//! bytes of the rewrite. Under `valgrind --tool=callgrind --toggle-collect='*McapRecorder*'`
//! it counts the writer's instructions without the run or the reading.
//!
//! Build it with the workspace (`cargo build --release --workspace --examples`): a build of
//! this crate alone resolves the shared dependencies' features differently.

use std::io::Cursor;
use std::path::Path;

use swarmrank_record::{ChunkCompression, McapRecorder, read_recording};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        return Err("usage: rerecord FILE.mcap [lz4|zstd|none]".into());
    };
    let compression: ChunkCompression = match args.get(2) {
        Some(c) => c.parse()?,
        None => ChunkCompression::default(),
    };
    let rec = read_recording(Path::new(path))?;
    let mut w = McapRecorder::with_compression(Cursor::new(Vec::new()), compression)?;
    w.scene(&rec.scene)?;
    for f in &rec.frames {
        w.step(f)?;
    }
    let (stats, out) = w.finish_into(rec.report.as_ref())?;
    println!(
        "{compression}: {} messages, {} payload bytes, {} file bytes",
        stats.messages,
        stats.payload_bytes,
        out.into_inner().len()
    );
    Ok(())
}
