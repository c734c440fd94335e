//! A column of the row files (`runs.csv`, `faults.csv`, their Parquet
//! files, `roc.runs.csv`): its name, its type and its unit. The lists of
//! columns are in [`super::rows`]; the Parquet writer and reader
//! ([`super::parquet`]) work from any list.

/// A column's type in `runs.parquet` / `faults.parquet`: what its CSV
/// cell's text is parsed into (and formatted back from, to the same text).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColType {
    /// INT64 (signed, so that readers' differences of counts do not wrap):
    /// a decimal integer from 0 to 2^63 - 1.
    U64,
    /// INT32 (signed): a decimal integer from 0 to 2^31 - 1.
    U32,
    /// BOOLEAN: `1` or `0`.
    Bool,
    /// DOUBLE, the value the (shortest round-trip) text denotes; an empty
    /// cell is null.
    F64,
    /// UTF8 (STRING logical type), stored dictionary-encoded (the page
    /// encoding; readers give plain strings); an empty cell is null.
    Str,
    /// LIST of DOUBLE from `;`-joined entries, an empty entry a null
    /// element; the column named gives the list's length (an empty cell is
    /// one null element when it says 1, no element when it says 0).
    F64List { len: &'static str },
}

/// One column of `runs.csv` / `faults.csv` (and of their Parquet files):
/// its name, its Parquet type and its unit (docs/interface.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    pub name: &'static str,
    pub ty: ColType,
    pub unit: &'static str,
}

pub(crate) const fn col(name: &'static str, ty: ColType, unit: &'static str) -> Column {
    Column { name, ty, unit }
}

pub(crate) const fn names<const N: usize>(cols: [Column; N]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = cols[i].name;
        i += 1;
    }
    out
}
