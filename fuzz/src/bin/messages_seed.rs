//! Seeds for `ingest_messages`: each MCAP file given becomes one structured input in
//! the output directory (its messages in file order, each on its topic's slot).
//!
//! `messages_seed OUT_DIR FILE.mcap...`; a file the reader refuses is left out.

use std::path::PathBuf;

fn main() {
    let mut args = std::env::args_os().skip(1).map(PathBuf::from);
    let Some(out) = args.next() else {
        eprintln!("usage: messages_seed OUT_DIR FILE.mcap...");
        std::process::exit(2);
    };
    std::fs::create_dir_all(&out).expect("creating the output directory");
    for file in args {
        let bytes = match std::fs::read(&file) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("{}: {e}", file.display());
                continue;
            }
        };
        let mut messages = Vec::new();
        let stream = match mcap::MessageStream::new(&bytes) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{}: {e}", file.display());
                continue;
            }
        };
        for m in stream {
            match m {
                Ok(m) => {
                    messages.push((unbolt_fuzz::slot_of(&m.channel.topic), m.data.into_owned()))
                }
                Err(e) => {
                    eprintln!("{}: stops at {e}", file.display());
                    break;
                }
            }
        }
        if messages.is_empty() {
            continue;
        }
        let name = file
            .file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        for flags in [0u8, 1] {
            let seed = unbolt_fuzz::encode_structured(flags, &messages);
            std::fs::write(out.join(format!("{name}-{flags}.bin")), seed).expect("writing a seed");
        }
        println!("{}: {} messages", file.display(), messages.len());
    }
}
