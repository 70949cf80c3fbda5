//! Flash and RAM of the firmware, from its ELF section headers.
//!
//! A 32-bit little-endian ELF's section table is all that is read, so this is ~60 lines here
//! rather than a dependency (the `object` crate would bring a parser for every format).
use std::path::Path;

/// Section sizes of a firmware image [bytes].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Sizes {
    /// Code: allocated, executable sections (.text).
    pub text: u64,
    /// Read-only data: allocated, neither writable nor executable (.rodata, .vector_table;
    /// the embedded policy files are here).
    pub rodata: u64,
    /// Initialised data: in RAM, its initial image also in flash (.data).
    pub data: u64,
    /// Zeroed data: in RAM only (.bss, .uninit; the policy buffers are here).
    pub bss: u64,
}

impl Sizes {
    /// What the part's flash holds: text + rodata (+ the .data image).
    pub fn flash(&self) -> u64 {
        self.text + self.rodata + self.data
    }

    /// Static RAM: data + bss (the stack is what is left of the RAM).
    pub fn ram(&self) -> u64 {
        self.data + self.bss
    }
}

/// Why an ELF could not be read.
#[derive(Debug)]
pub enum ElfError {
    Io(std::io::Error),
    /// Not a 32-bit little-endian ELF, or a truncated section table.
    Format(&'static str),
}

impl std::fmt::Display for ElfError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ElfError::Io(e) => write!(f, "firmware ELF: {e}"),
            ElfError::Format(what) => write!(f, "firmware ELF: {what}"),
        }
    }
}

impl std::error::Error for ElfError {}

const SHT_NOBITS: u32 = 8;
const SHF_WRITE: u32 = 0x1;
const SHF_ALLOC: u32 = 0x2;
const SHF_EXECINSTR: u32 = 0x4;

/// Reads the section sizes of the ELF at `path`.
pub fn sizes(path: &Path) -> Result<Sizes, ElfError> {
    sizes_of(&msgs::file::read_bounded(path, 256 << 20).map_err(|e| {
        ElfError::Io(match e {
            msgs::file::ReadError::Io { error, .. } => error,
            e => std::io::Error::other(e.to_string()),
        })
    })?)
}

/// Section sizes of an ELF image in memory.
pub fn sizes_of(b: &[u8]) -> Result<Sizes, ElfError> {
    if b.len() < 52 || &b[..4] != b"\x7fELF" {
        return Err(ElfError::Format("not an ELF file"));
    }
    if b[4] != 1 || b[5] != 1 {
        return Err(ElfError::Format("not a 32-bit little-endian ELF"));
    }
    let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let (shoff, shentsize, shnum) = (u32_at(32) as usize, u16_at(46), u16_at(48));
    if shentsize < 40 || shoff + shnum * shentsize > b.len() {
        return Err(ElfError::Format("truncated section table"));
    }
    let mut s = Sizes::default();
    for k in 0..shnum {
        let h = shoff + k * shentsize;
        let (kind, flags, size) = (u32_at(h + 4), u32_at(h + 8), u64::from(u32_at(h + 20)));
        if flags & SHF_ALLOC == 0 {
            continue;
        }
        if kind == SHT_NOBITS {
            s.bss += size;
        } else if flags & SHF_WRITE != 0 {
            s.data += size;
        } else if flags & SHF_EXECINSTR != 0 {
            s.text += size;
        } else {
            s.rodata += size;
        }
    }
    Ok(s)
}
