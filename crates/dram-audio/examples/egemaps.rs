//! Writes the 25 LLDs of a WAV file as CSV (used by
//! `scripts/compare_opensmile.py`; the product's command is
//! `dram features`).
//!
//! Usage: `egemaps IN.wav OUT.csv [FPS] [CHANNEL]` (FPS defaults to 100).

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: egemaps IN.wav OUT.csv [FPS] [CHANNEL]");
        return ExitCode::from(2);
    }
    let fps: f64 = match args.get(3).map(|s| s.parse()) {
        None => 100.0,
        Some(Ok(v)) => v,
        Some(Err(e)) => {
            eprintln!("bad FPS {:?}: {e}", args[3]);
            return ExitCode::from(2);
        }
    };
    let channel: u16 = match args.get(4).map(|s| s.parse()) {
        None => 0,
        Some(Ok(v)) => v,
        Some(Err(e)) => {
            eprintln!("bad CHANNEL {:?}: {e}", args[4]);
            return ExitCode::from(2);
        }
    };
    let run = || -> Result<usize, dram_audio::AudioError> {
        let wav = dram_audio::read_wav(&args[1], channel)?;
        let f = dram_audio::extract(&wav, fps)?;
        f.write_csv(&args[2])?;
        Ok(f.frames)
    };
    match run() {
        Ok(n) => {
            eprintln!("{n} frames -> {}", args[2]);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
