//! `runs.parquet` and `faults.parquet`: the rows of `runs.csv` and
//! `faults.csv` with typed columns, both ways.
//!
//! The schema comes from the column lists of [`super::rows`]
//! ([`RUNS_SCHEMA`](super::rows::RUNS_SCHEMA), [`FAULTS_SCHEMA`](super::rows::FAULTS_SCHEMA)):
//! each cell's CSV text is parsed into its column's type when written, and
//! formatted back to the same text when read, so a Parquet file reads back
//! as the very records of its CSV (floats are shortest round-trip decimals
//! in the CSV, so a DOUBLE holds exactly the value the text denotes).
//! Writing streams: row groups of [`GROUP_ROWS`] rows (the last one
//! shorter), whatever the parts (chunks, shards) the rows come from, so that
//! a file's bytes do not depend on the chunk size or the sharding.

use super::columns::{ColType, Column};
use crate::store::{csv_number, OutputDir};
use crate::{Error, Result};
use parquet::basic::{Compression, IntType, LogicalType, Repetition, Type as Physical};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int32Type, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::types::Type;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The most rows in one row group.
pub const GROUP_ROWS: usize = 1 << 16;

fn pq_err(what: &Path, e: parquet::errors::ParquetError) -> Error {
    Error::Parquet {
        path: what.to_path_buf(),
        source: e,
    }
}

fn bad(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Usage(format!("{}: {e}", path.display()))
}

/// The Parquet schema of `cols`.
pub fn schema(cols: &[Column]) -> std::result::Result<Type, parquet::errors::ParquetError> {
    let prim = |name: &str, t: Physical, rep: Repetition, lt: Option<LogicalType>| {
        Type::primitive_type_builder(name, t)
            .with_repetition(rep)
            .with_logical_type(lt)
            .build()
    };
    let mut fields = Vec::with_capacity(cols.len());
    for c in cols {
        let t = match c.ty {
            ColType::U64 => prim(
                c.name,
                Physical::INT64,
                Repetition::REQUIRED,
                Some(LogicalType::Integer(IntType {
                    bit_width: 64,
                    is_signed: true,
                })),
            )?,
            ColType::U32 => prim(
                c.name,
                Physical::INT32,
                Repetition::REQUIRED,
                Some(LogicalType::Integer(IntType {
                    bit_width: 32,
                    is_signed: true,
                })),
            )?,
            ColType::Bool => prim(c.name, Physical::BOOLEAN, Repetition::REQUIRED, None)?,
            ColType::F64 => prim(c.name, Physical::DOUBLE, Repetition::OPTIONAL, None)?,
            ColType::Str => prim(
                c.name,
                Physical::BYTE_ARRAY,
                Repetition::OPTIONAL,
                Some(LogicalType::String),
            )?,
            ColType::F64List { .. } => {
                let element = prim("element", Physical::DOUBLE, Repetition::OPTIONAL, None)?;
                let list = Type::group_type_builder("list")
                    .with_repetition(Repetition::REPEATED)
                    .with_fields(vec![Arc::new(element)])
                    .build()?;
                Type::group_type_builder(c.name)
                    .with_repetition(Repetition::REQUIRED)
                    .with_logical_type(Some(LogicalType::List))
                    .with_fields(vec![Arc::new(list)])
                    .build()?
            }
        };
        fields.push(Arc::new(t));
    }
    Type::group_type_builder("schema")
        .with_fields(fields)
        .build()
}

/// Where a part of a table is read from.
fn is_parquet(p: &Path) -> bool {
    p.extension().is_some_and(|e| e == "parquet")
}

/// Calls `f` with the records of `part` (a CSV or Parquet file of `cols`),
/// at most [`GROUP_ROWS`] at a time, in order.
pub(crate) fn for_each_group(
    part: &Path,
    cols: &[Column],
    f: &mut dyn FnMut(&[csv::StringRecord], usize) -> Result<()>,
) -> Result<()> {
    if is_parquet(part) {
        let reader = open(part, cols)?;
        let mut first = 0;
        for g in 0..reader.num_row_groups() {
            let rg = reader.get_row_group(g).map_err(|e| bad(part, e))?;
            let mut buf = Vec::new();
            for row in rg.get_row_iter(None).map_err(|e| bad(part, e))? {
                let row = row.map_err(|e| bad(part, e))?;
                buf.push(text_record(part, cols, &row)?);
                if buf.len() == GROUP_ROWS {
                    f(&buf, first)?;
                    first += buf.len();
                    buf.clear();
                }
            }
            if !buf.is_empty() {
                f(&buf, first)?;
                first += buf.len();
            }
        }
        return Ok(());
    }
    let mut rdr = csv::Reader::from_path(part).map_err(|e| bad(part, e))?;
    let h: Vec<String> = rdr
        .headers()
        .map_err(|e| bad(part, e))?
        .iter()
        .map(String::from)
        .collect();
    if !h.iter().map(String::as_str).eq(cols.iter().map(|c| c.name)) {
        return Err(bad(part, format!("unexpected columns {h:?}")));
    }
    let mut buf = Vec::new();
    let mut first = 0;
    for r in rdr.records() {
        buf.push(r.map_err(|e| Error::Input {
            path: part.to_path_buf(),
            line: e.position().map(|p| p.line() as usize).unwrap_or(0),
            column: 1,
            message: e.to_string(),
        })?);
        if buf.len() == GROUP_ROWS {
            f(&buf, first)?;
            first += buf.len();
            buf.clear();
        }
    }
    if !buf.is_empty() {
        f(&buf, first)?;
    }
    Ok(())
}

/// Opens a Parquet file of `cols`, checking its columns' names.
fn open(path: &Path, cols: &[Column]) -> Result<SerializedFileReader<std::fs::File>> {
    let f = std::fs::File::open(path).map_err(|e| bad(path, e))?;
    let reader = SerializedFileReader::new(f).map_err(|e| bad(path, e))?;
    let names: Vec<String> = reader
        .metadata()
        .file_metadata()
        .schema()
        .get_fields()
        .iter()
        .map(|t| t.name().to_string())
        .collect();
    if !names
        .iter()
        .map(String::as_str)
        .eq(cols.iter().map(|c| c.name))
    {
        return Err(bad(path, format!("unexpected columns {names:?}")));
    }
    Ok(reader)
}

/// All records of a Parquet file of `cols`, as the CSV's text.
pub fn read_records(path: &Path, cols: &[Column]) -> Result<Vec<csv::StringRecord>> {
    let mut out = Vec::new();
    for_each_group(path, cols, &mut |recs, _| {
        out.extend_from_slice(recs);
        Ok(())
    })?;
    Ok(out)
}

/// The key-value metadata of a Parquet file.
pub fn key_values(path: &Path) -> Result<Vec<(String, String)>> {
    let f = std::fs::File::open(path).map_err(|e| bad(path, e))?;
    let reader = SerializedFileReader::new(f).map_err(|e| bad(path, e))?;
    Ok(reader
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|kv| {
            kv.iter()
                .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default())
}

/// One row's cells as the CSV writes them.
fn text_record(
    path: &Path,
    cols: &[Column],
    row: &parquet::record::Row,
) -> Result<csv::StringRecord> {
    let mut rec = csv::StringRecord::with_capacity(128, cols.len());
    for ((name, field), c) in row.get_column_iter().zip(cols) {
        let wrong = || {
            bad(
                path,
                format!("column {name}: unexpected value {field:?} for {:?}", c.ty),
            )
        };
        let double = |f: &Field| match f {
            Field::Double(x) => Ok(csv_number(*x)),
            Field::Null => Ok(String::new()),
            _ => Err(wrong()),
        };
        let text = match (c.ty, field) {
            // signed since the counts' differences must not wrap in
            // readers; files written before hold the unsigned types
            (ColType::U64, Field::Long(x)) if *x >= 0 => x.to_string(),
            (ColType::U32, Field::Int(x)) if *x >= 0 => x.to_string(),
            (ColType::U64, Field::ULong(x)) => x.to_string(),
            (ColType::U32, Field::UInt(x)) => x.to_string(),
            (ColType::Bool, Field::Bool(b)) => if *b { "1" } else { "0" }.to_string(),
            (ColType::F64, f) => double(f)?,
            (ColType::Str, Field::Str(s)) => s.clone(),
            (ColType::Str, Field::Null) => String::new(),
            (ColType::F64List { .. }, Field::ListInternal(l)) => l
                .elements()
                .iter()
                .map(double)
                .collect::<Result<Vec<_>>>()?
                .join(";"),
            _ => return Err(wrong()),
        };
        rec.push_field(&text);
    }
    if rec.len() != cols.len() {
        return Err(bad(path, "a row with missing columns"));
    }
    Ok(rec)
}

/// The campaign's identity and the columns' units, for a file's metadata.
pub(crate) fn metadata(identity: &[(&str, String)], cols: &[Column]) -> Vec<KeyValue> {
    let units: serde_json::Map<String, serde_json::Value> = cols
        .iter()
        .map(|c| (c.name.to_string(), c.unit.into()))
        .collect();
    identity
        .iter()
        .map(|(k, v)| KeyValue::new(format!("platoon.{k}"), v.clone()))
        .chain([
            KeyValue::new(
                "platoon.version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            ),
            KeyValue::new(
                "platoon.units".to_string(),
                serde_json::Value::Object(units).to_string(),
            ),
        ])
        .collect()
}

/// Writes `out`'s `name` (durably) from the records of `parts` (CSV or
/// Parquet files of `cols`), in row groups of [`GROUP_ROWS`] rows, with `identity` (key, value) in the file metadata.
pub(crate) fn write(
    out: &OutputDir,
    name: &str,
    cols: &[Column],
    identity: &[(&str, String)],
    parts: &[PathBuf],
) -> Result<()> {
    let p = out.path(name);
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(metadata(identity, cols)))
        .set_created_by(format!("platoon {}", env!("CARGO_PKG_VERSION")))
        .build();
    let f = out.create_file(name)?;
    let w = std::io::BufWriter::with_capacity(1 << 20, f);
    let mut fw = SerializedFileWriter::new(
        w,
        Arc::new(schema(cols).map_err(|e| pq_err(&p, e))?),
        Arc::new(props),
    )
    .map_err(|e| pq_err(&p, e))?;
    // row groups of GROUP_ROWS rows across the parts (the last one shorter),
    // each record with where it came from (part, row) for error messages
    let mut buf: Vec<csv::StringRecord> = Vec::with_capacity(GROUP_ROWS);
    let mut origin: Vec<(usize, usize)> = Vec::with_capacity(GROUP_ROWS);
    for (pi, part) in parts.iter().enumerate() {
        for_each_group(part, cols, &mut |recs, first| {
            for (i, r) in recs.iter().enumerate() {
                buf.push(r.clone());
                origin.push((pi, first + i));
                if buf.len() == GROUP_ROWS {
                    write_group(&mut fw, cols, &buf, parts, &origin, &p)?;
                    buf.clear();
                    origin.clear();
                }
            }
            Ok(())
        })?;
    }
    if !buf.is_empty() {
        write_group(&mut fw, cols, &buf, parts, &origin, &p)?;
    }
    let w = fw.into_inner().map_err(|e| pq_err(&p, e))?;
    let f = w
        .into_inner()
        .map_err(|e| Error::io(name, e.into_error()))?;
    f.sync_all().map_err(|e| Error::io(name, e))
}

fn write_group<W: std::io::Write + Send>(
    fw: &mut SerializedFileWriter<W>,
    cols: &[Column],
    recs: &[csv::StringRecord],
    parts: &[PathBuf],
    origin: &[(usize, usize)],
    dst: &Path,
) -> Result<()> {
    // the cell's position in its part (line 1 is a CSV's header)
    let cell_err = |row: usize, k: usize, what: &str| Error::Input {
        path: parts[origin[row].0].clone(),
        line: origin[row].1 + 2,
        column: 1,
        message: format!("column {}: {what}", cols[k].name),
    };
    let pe = |e| pq_err(dst, e);
    let mut rg = fw.next_row_group().map_err(pe)?;
    for (k, c) in cols.iter().enumerate() {
        let mut cw = rg
            .next_column()
            .map_err(pe)?
            .ok_or_else(|| Error::Other(format!("{}: fewer columns", dst.display())))?;
        let cell = |i: usize| recs[i].get(k).ok_or_else(|| cell_err(i, k, "missing"));
        let double = |i: usize, s: &str| {
            s.parse::<f64>()
                .map_err(|_| cell_err(i, k, "expected a number"))
        };
        match c.ty {
            ColType::U64 => {
                let v = (0..recs.len())
                    .map(|i| {
                        cell(i)?
                            .parse::<i64>()
                            .ok()
                            .filter(|x| *x >= 0)
                            .ok_or_else(|| cell_err(i, k, "expected an integer from 0 to 2^63 - 1"))
                    })
                    .collect::<Result<Vec<i64>>>()?;
                cw.typed::<Int64Type>()
                    .write_batch(&v, None, None)
                    .map_err(pe)?;
            }
            ColType::U32 => {
                let v = (0..recs.len())
                    .map(|i| {
                        cell(i)?
                            .parse::<i32>()
                            .ok()
                            .filter(|x| *x >= 0)
                            .ok_or_else(|| cell_err(i, k, "expected an integer from 0 to 2^31 - 1"))
                    })
                    .collect::<Result<Vec<i32>>>()?;
                cw.typed::<Int32Type>()
                    .write_batch(&v, None, None)
                    .map_err(pe)?;
            }
            ColType::Bool => {
                let v = (0..recs.len())
                    .map(|i| match cell(i)? {
                        "1" => Ok(true),
                        "0" => Ok(false),
                        _ => Err(cell_err(i, k, "expected 1 or 0")),
                    })
                    .collect::<Result<Vec<bool>>>()?;
                cw.typed::<BoolType>()
                    .write_batch(&v, None, None)
                    .map_err(pe)?;
            }
            ColType::F64 => {
                let (mut v, mut def) = (Vec::new(), Vec::with_capacity(recs.len()));
                for i in 0..recs.len() {
                    let s = cell(i)?;
                    if s.is_empty() {
                        def.push(0);
                    } else {
                        def.push(1);
                        v.push(double(i, s)?);
                    }
                }
                cw.typed::<DoubleType>()
                    .write_batch(&v, Some(&def), None)
                    .map_err(pe)?;
            }
            ColType::Str => {
                let (mut v, mut def) = (Vec::new(), Vec::with_capacity(recs.len()));
                for i in 0..recs.len() {
                    let s = cell(i)?;
                    if s.is_empty() {
                        def.push(0);
                    } else {
                        def.push(1);
                        v.push(ByteArray::from(s));
                    }
                }
                cw.typed::<ByteArrayType>()
                    .write_batch(&v, Some(&def), None)
                    .map_err(pe)?;
            }
            ColType::F64List { len } => {
                let lk = cols
                    .iter()
                    .position(|c| c.name == len)
                    .ok_or_else(|| Error::Other(format!("no column {len}")))?;
                let (mut v, mut def, mut rep) = (Vec::new(), Vec::new(), Vec::new());
                for (i, rec) in recs.iter().enumerate() {
                    let n: usize = rec
                        .get(lk)
                        .and_then(|s| s.parse().ok())
                        .ok_or_else(|| cell_err(i, lk, "expected an integer"))?;
                    let s = cell(i)?;
                    if n == 0 {
                        if !s.is_empty() {
                            return Err(cell_err(i, k, &format!("entries while {len} is 0")));
                        }
                        // an empty list
                        def.push(0);
                        rep.push(0);
                        continue;
                    }
                    let entries: Vec<&str> = s.split(';').collect();
                    if entries.len() != n {
                        return Err(cell_err(
                            i,
                            k,
                            &format!("{} entries, {len} says {n}", entries.len()),
                        ));
                    }
                    for (j, e) in entries.iter().enumerate() {
                        rep.push(if j == 0 { 0 } else { 1 });
                        if e.is_empty() {
                            def.push(1);
                        } else {
                            def.push(2);
                            v.push(double(i, e)?);
                        }
                    }
                }
                cw.typed::<DoubleType>()
                    .write_batch(&v, Some(&def), Some(&rep))
                    .map_err(pe)?;
            }
        }
        cw.close().map_err(pe)?;
    }
    rg.close().map_err(pe)?;
    Ok(())
}
