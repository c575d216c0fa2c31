//! The streaming hot path allocates nothing after construction.
//!
//! A counting global allocator (test binary only) wraps the system one; it
//! counts only on threads that ask for it, so the test harness's own
//! allocations on other threads do not interfere.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use dram_audio::{Config, NUM_LLD, StreamingExtractor};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether allocations of this thread are counted (const-initialised, so
    /// reading it never allocates).
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn counted() -> bool {
    COUNTED.try_with(|c| c.get()).unwrap_or(false)
}

/// Counts this thread's allocations while alive (and holds the lock that
/// keeps the tests apart); stops counting before it lets go of the lock, so
/// the harness's own work on this thread afterwards is never counted while
/// another test measures.
struct Measuring {
    _serial: std::sync::MutexGuard<'static, ()>,
}

impl Measuring {
    fn start() -> Measuring {
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        COUNTED.with(|c| c.set(true));
        Measuring { _serial: serial }
    }
}

impl Drop for Measuring {
    fn drop(&mut self) {
        let _ = COUNTED.try_with(|c| c.set(false));
    }
}
/// Largest single allocation (bytes) since the last reset.
static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every method forwards to `System` with the caller's arguments
// unchanged, so `System`'s guarantees carry over; the counter has no effect
// on the memory handed out.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counted() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's (a valid, non-zero layout).
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` with `layout` (every
        // allocation of this program goes through `alloc` above).
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counted() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            LARGEST.fetch_max(new_size, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged; `ptr` and `layout` come from `System`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The counters are process-wide: tests that read them run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn signal(rate: u32, seconds: f64) -> Vec<f32> {
    // A buzzy vowel-like tone with a pitch glide, and a noisy tail.
    let n = (rate as f64 * seconds) as usize;
    let mut phase = 0.0f64;
    let mut s: u32 = 1;
    (0..n)
        .map(|i| {
            let t = i as f64 / rate as f64;
            phase += 2.0 * std::f64::consts::PI * (110.0 + 40.0 * t) / rate as f64;
            let tone: f64 = (1..8).map(|h| (h as f64 * phase).sin() / h as f64).sum();
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let noise = (s >> 8) as f64 / (1u32 << 24) as f64 - 0.5;
            (if t < seconds * 0.7 { 0.2 * tone } else { 0.1 * noise }) as f32
        })
        .collect()
}

#[test]
fn pushes_and_pops_do_not_allocate() {
    let _measuring = Measuring::start();
    for rate in [16000u32, 44100] {
        let x = signal(rate, 2.0);
        let hop = rate as usize / 100;
        let mut s = StreamingExtractor::new(rate, &Config::default(), 90.0).unwrap();
        let mut out = [0.0f32; NUM_LLD];
        // Warm up: the first frames run the same code, but count from a
        // steady state anyway.
        for c in x[..hop * 20].chunks(hop) {
            s.push(c).unwrap();
            while s.pop_frame(&mut out) {}
        }
        let before = ALLOCS.load(Ordering::Relaxed);
        let mut frames = 0;
        for c in x[hop * 20..].chunks(hop) {
            s.push(c).unwrap();
            while s.pop_frame(&mut out) {
                frames += 1;
            }
        }
        s.finish();
        while s.pop_frame(&mut out) {
            frames += 1;
        }
        let after = ALLOCS.load(Ordering::Relaxed);
        assert!(frames > 150, "{frames} frames");
        assert_eq!(after - before, 0, "rate {rate}: {} allocations in the hot path", after - before);
        // Irregular chunk sizes, up to the maximum push, too.
        s.reset();
        let before = ALLOCS.load(Ordering::Relaxed);
        let mut at = 0;
        let mut k = 0usize;
        while at < x.len() {
            let n = (37 + 977 * k) % s.max_push_samples().min(5000) + 1;
            let n = n.min(x.len() - at);
            s.push(&x[at..at + n]).unwrap();
            at += n;
            k += 1;
            while s.pop_frame(&mut out) {}
        }
        assert_eq!(ALLOCS.load(Ordering::Relaxed) - before, 0, "rate {rate}: irregular chunks allocated");
    }
}

/// A 16-bit mono WAV whose headers claim `claimed` data bytes and hold
/// `samples`.
fn lying_wav(samples: usize, claimed: u32) -> Vec<u8> {
    let mut v = Vec::new();
    v.extend_from_slice(b"RIFF");
    v.extend_from_slice(&u32::MAX.to_le_bytes());
    v.extend_from_slice(b"WAVEfmt ");
    v.extend_from_slice(&16u32.to_le_bytes());
    for x in [1u16, 1] {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v.extend_from_slice(&16000u32.to_le_bytes());
    v.extend_from_slice(&32000u32.to_le_bytes());
    for x in [2u16, 16] {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v.extend_from_slice(b"data");
    v.extend_from_slice(&claimed.to_le_bytes());
    for i in 0..samples {
        v.extend_from_slice(&((i as i16).wrapping_mul(97)).to_le_bytes());
    }
    v
}

#[test]
fn a_lying_header_never_sizes_an_allocation() {
    let _measuring = Measuring::start();
    let dir = std::env::temp_dir().join(format!("dram-audio-noalloc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("lies.wav");
    let bytes = lying_wav(1000, 0xFFFF_FFF0);
    std::fs::write(&path, &bytes).unwrap();
    LARGEST.store(0, Ordering::Relaxed);
    let w = dram_audio::read_wav(&path, 0).unwrap();
    let largest = LARGEST.load(Ordering::Relaxed);
    assert_eq!(w.frames(), 1000);
    assert!(w.data_truncated());
    // The one big buffer is the file itself (which proves the counter
    // counts); nothing is sized from the claimed 4 GB.
    assert!(largest >= bytes.len() / 2, "the file buffer was not seen: {largest}");
    assert!(largest <= bytes.len(), "largest allocation {largest} > file size {}", bytes.len());
    LARGEST.store(0, Ordering::Relaxed);
    let w = dram_audio::parse_wav(&bytes, 0).unwrap();
    assert_eq!(w.frames(), 1000);
    assert!(LARGEST.load(Ordering::Relaxed) <= bytes.len());
    std::fs::remove_dir_all(&dir).unwrap();
}
