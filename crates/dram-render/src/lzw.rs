//! The variable-code-length LZW compression of GIF image data (GIF89a
//! specification, appendix F): codes are written least-significant bit
//! first, start at `min_code_size + 1` bits, grow up to 12 bits, and a clear
//! code resets the table when it is full. The code-size schedule follows
//! giflib's encoder (the width grows as soon as the next free code no longer
//! fits), which is what every decoder expects.

/// Largest code GIF allows (12 bits).
const MAX_CODE: u32 = 4095;
/// Slots of the string table's hash (a power of two, at most half full).
const SLOTS: usize = 8192;

/// Packs codes into bytes, least-significant bit first.
struct BitWriter {
    out: Vec<u8>,
    acc: u32,
    bits: u32,
}

impl BitWriter {
    fn write(&mut self, code: u32, width: u32) {
        self.acc |= code << self.bits;
        self.bits += width;
        while self.bits >= 8 {
            self.out.push((self.acc & 0xFF) as u8);
            self.acc >>= 8;
            self.bits -= 8;
        }
    }

    fn finish(mut self) -> Vec<u8> {
        if self.bits > 0 {
            self.out.push((self.acc & 0xFF) as u8);
        }
        self.out
    }
}

/// The string table: (prefix code, next index) -> code, open addressing.
struct Table {
    keys: Vec<u32>,
    codes: Vec<u16>,
}

impl Table {
    fn new() -> Table {
        Table { keys: vec![0; SLOTS], codes: vec![0; SLOTS] }
    }

    fn clear(&mut self) {
        self.keys.fill(0);
    }

    fn slot(key: u32) -> usize {
        (key.wrapping_mul(2_654_435_761) >> 19) as usize & (SLOTS - 1)
    }

    /// Key 0 marks an empty slot, so keys are offset by one.
    fn get(&self, prefix: u32, index: u8) -> Option<u32> {
        let key = ((prefix << 8) | u32::from(index)) + 1;
        let mut s = Self::slot(key);
        loop {
            match self.keys[s] {
                0 => return None,
                k if k == key => return Some(u32::from(self.codes[s])),
                _ => s = (s + 1) & (SLOTS - 1),
            }
        }
    }

    fn insert(&mut self, prefix: u32, index: u8, code: u32) {
        let key = ((prefix << 8) | u32::from(index)) + 1;
        let mut s = Self::slot(key);
        while self.keys[s] != 0 {
            s = (s + 1) & (SLOTS - 1);
        }
        self.keys[s] = key;
        self.codes[s] = code as u16;
    }
}

/// Compresses palette indices (each `< 2^min_code_size`, `min_code_size`
/// in `2..=8`) into a GIF LZW code stream (without the sub-block framing).
pub(crate) fn compress(indices: &[u8], min_code_size: u8) -> Vec<u8> {
    let m = u32::from(min_code_size.clamp(2, 8));
    let clear = 1u32 << m;
    let eoi = clear + 1;
    let mut w = BitWriter { out: Vec::with_capacity(indices.len() / 2 + 16), acc: 0, bits: 0 };
    let mut table = Table::new();
    let mut width = m + 1;
    let mut next = eoi + 1;
    let mask = (clear - 1) as u8;

    // Writes a code, then widens the codes once the next free one needs it.
    let emit = |w: &mut BitWriter, code: u32, width: &mut u32, next: u32| {
        w.write(code, *width);
        if next >= (1 << *width) && *width < 12 {
            *width += 1;
        }
    };

    emit(&mut w, clear, &mut width, next);
    let mut iter = indices.iter().map(|&i| i & mask);
    let Some(first) = iter.next() else {
        emit(&mut w, eoi, &mut width, next);
        return w.finish();
    };
    let mut prefix = u32::from(first);
    for k in iter {
        if let Some(code) = table.get(prefix, k) {
            prefix = code;
            continue;
        }
        emit(&mut w, prefix, &mut width, next);
        if next >= MAX_CODE {
            emit(&mut w, clear, &mut width, next);
            table.clear();
            next = eoi + 1;
            width = m + 1;
        } else {
            table.insert(prefix, k, next);
            next += 1;
        }
        prefix = u32::from(k);
    }
    emit(&mut w, prefix, &mut width, next);
    emit(&mut w, eoi, &mut width, next);
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_and_single() {
        // Clear (4) then end (5) at 3 bits: 100 101 -> 0b00101100.
        assert_eq!(compress(&[], 2), vec![0b0010_1100]);
        // Clear 4, index 1, end 5: 100, 001, 101 -> bits 100 001 101 -> 0b01_001_100, 0b1.
        assert_eq!(compress(&[1], 2), vec![0b0100_1100, 0b0000_0001]);
    }
}
