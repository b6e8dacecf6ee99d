//! Our typed columns ([`ColumnData`]) to Arrow arrays, and Arrow arrays back.
//!
//! Vectors move into Arrow buffers without a copy. Strings that repeat — the session id
//! of every row, status letters, pair names, statuses — become dictionary arrays, so the
//! Parquet writer hashes each distinct value once (its dictionary cache) rather than once
//! per row; the file's Arrow schema still says `Utf8`, so every reader sees strings.
//! Read back, a string column is either materialised ([`ColumnData::Str`]) or, when the
//! reader asks for labels, kept as indices into its few values ([`ColumnData::Labels`]).

use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int64Type, UInt8Type, UInt16Type, UInt32Type, UInt64Type};
use arrow_array::{
    Array, ArrayRef, ArrowPrimitiveType, BooleanArray, DictionaryArray, Float64Array, Int64Array, StringArray,
    UInt8Array, UInt16Array, UInt32Array, UInt64Array,
};
use arrow_schema::DataType;

use super::error::Mismatch;
use crate::common::columns::{ColumnData, ColumnSpec, ColumnType};

/// Arrow's type for a column of `t`.
pub fn data_type(t: ColumnType) -> DataType {
    match t {
        ColumnType::U64 => DataType::UInt64,
        ColumnType::U32 => DataType::UInt32,
        ColumnType::U8 => DataType::UInt8,
        ColumnType::I64 => DataType::Int64,
        ColumnType::F64 => DataType::Float64,
        ColumnType::Bool => DataType::Boolean,
        ColumnType::Utf8 => DataType::Utf8,
    }
}

/// The type string columns are read as when labels are asked for.
pub fn label_type() -> DataType {
    DataType::Dictionary(Box::new(DataType::UInt16), Box::new(DataType::Utf8))
}

fn dictionary(keys: Vec<u16>, values: &[String]) -> ArrayRef {
    let values: ArrayRef = Arc::new(StringArray::from_iter_values(values.iter()));
    Arc::new(DictionaryArray::<UInt16Type>::new(UInt16Array::from(keys), values))
}

/// The Arrow array of a column.
pub fn array(c: &ColumnSpec, d: ColumnData) -> Result<ArrayRef, Mismatch> {
    let bad = || Mismatch::Data {
        column: c.name.clone(),
        expected: c.ty,
    };
    Ok(match (c.ty, d) {
        (ColumnType::U64, ColumnData::U64(v)) => Arc::new(UInt64Array::from(v)),
        (ColumnType::U64, ColumnData::OptU64(v)) => Arc::new(UInt64Array::from(v)),
        (ColumnType::U32, ColumnData::U32(v)) => Arc::new(UInt32Array::from(v)),
        (ColumnType::U8, ColumnData::U8(v)) => Arc::new(UInt8Array::from(v)),
        (ColumnType::U8, ColumnData::OptU8(v)) => Arc::new(UInt8Array::from(v)),
        (ColumnType::I64, ColumnData::I64(v)) => Arc::new(Int64Array::from(v)),
        (ColumnType::F64, ColumnData::F64(v)) => {
            // NaN means null in nullable columns; most batches have none, and then the
            // array needs no validity buffer
            let nulls = (c.nullable && v.iter().any(|x| x.is_nan()))
                .then(|| arrow_buffer::NullBuffer::from_iter(v.iter().map(|x| !x.is_nan())));
            Arc::new(Float64Array::new(v.into(), nulls))
        }
        (ColumnType::Bool, ColumnData::Bool(v)) => Arc::new(BooleanArray::from(v)),
        (ColumnType::Utf8, ColumnData::Str(v)) => Arc::new(StringArray::from_iter_values(v.iter())),
        (ColumnType::Utf8, ColumnData::Char(v)) => {
            // the distinct letters, in order of appearance, and each row's index
            let mut slot = [u16::MAX; 256];
            let mut values = Vec::new();
            let keys = v
                .iter()
                .map(|&b| {
                    if slot[b as usize] == u16::MAX {
                        slot[b as usize] = values.len() as u16;
                        values.push(char::from(b).to_string());
                    }
                    slot[b as usize]
                })
                .collect();
            dictionary(keys, &values)
        }
        (ColumnType::Utf8, ColumnData::ConstStr(s, n)) => dictionary(vec![0; n], &[s]),
        (ColumnType::Utf8, ColumnData::Labels(keys, values)) => {
            if keys.iter().any(|&k| k as usize >= values.len()) {
                return Err(bad());
            }
            dictionary(keys, &values)
        }
        _ => return Err(bad()),
    })
}

/// An empty column to append a file's `t` values to (`labels`: a string column as labels).
pub fn empty(t: &DataType, nullable: bool, labels: bool) -> ColumnData {
    match t {
        DataType::UInt64 if nullable => ColumnData::OptU64(Vec::new()),
        DataType::UInt64 => ColumnData::U64(Vec::new()),
        DataType::UInt32 => ColumnData::U32(Vec::new()),
        DataType::UInt8 if nullable => ColumnData::OptU8(Vec::new()),
        DataType::UInt8 => ColumnData::U8(Vec::new()),
        DataType::Int64 => ColumnData::I64(Vec::new()),
        DataType::Float64 => ColumnData::F64(Vec::new()),
        DataType::Boolean => ColumnData::Bool(Vec::new()),
        _ if labels => ColumnData::Labels(Vec::new(), Arc::from(Vec::<String>::new())),
        _ => ColumnData::Str(Vec::new()),
    }
}

/// The values of a primitive array without nulls, moved out of its buffer when nothing
/// else holds it (the reader's batches are built on vectors: no copy), copied otherwise.
fn values_of<T: ArrowPrimitiveType>(arr: ArrayRef) -> Vec<T::Native> {
    let p = arr.as_primitive::<T>().clone();
    drop(arr);
    let (_, values, _) = p.into_parts();
    values
        .into_inner()
        .into_vec::<T::Native>()
        .unwrap_or_else(|shared| shared.typed_data::<T::Native>().to_vec())
}

/// Appends an array read from a file to a column, moving its buffer in when the column
/// is empty and the array is a primitive one without nulls (a batch as long as the read:
/// a row group's values are then decoded once and never copied).
pub fn append_owned(col: &mut ColumnData, arr: ArrayRef) -> Result<(), Mismatch> {
    let plain = arr.null_count() == 0 && col.is_empty();
    match col {
        ColumnData::U64(v) if plain && arr.data_type() == &DataType::UInt64 => *v = values_of::<UInt64Type>(arr),
        ColumnData::U32(v) if plain && arr.data_type() == &DataType::UInt32 => *v = values_of::<UInt32Type>(arr),
        ColumnData::U8(v) if plain && arr.data_type() == &DataType::UInt8 => *v = values_of::<UInt8Type>(arr),
        ColumnData::I64(v) if plain && arr.data_type() == &DataType::Int64 => *v = values_of::<Int64Type>(arr),
        ColumnData::F64(v) if plain && arr.data_type() == &DataType::Float64 => *v = values_of::<Float64Type>(arr),
        _ => append(col, arr.as_ref())?,
    }
    Ok(())
}

/// Appends an array read from a file to a column.
pub fn append(col: &mut ColumnData, arr: &dyn Array) -> Result<(), Mismatch> {
    match col {
        ColumnData::U64(v) => v.extend(arr.as_primitive::<UInt64Type>().values().iter()),
        ColumnData::OptU64(v) => v.extend(arr.as_primitive::<UInt64Type>().iter()),
        ColumnData::U32(v) => v.extend(arr.as_primitive::<UInt32Type>().values().iter()),
        ColumnData::U8(v) => v.extend(arr.as_primitive::<UInt8Type>().values().iter()),
        ColumnData::OptU8(v) => v.extend(arr.as_primitive::<UInt8Type>().iter()),
        ColumnData::I64(v) => v.extend(arr.as_primitive::<Int64Type>().values().iter()),
        ColumnData::F64(v) => {
            let a = arr.as_primitive::<Float64Type>();
            match a.nulls().filter(|n| n.null_count() > 0) {
                None => v.extend_from_slice(a.values()),
                Some(_) => v.extend(a.iter().map(|x| x.unwrap_or(f64::NAN))),
            }
        }
        ColumnData::Bool(v) => v.extend(arr.as_boolean().iter().map(|x| x.unwrap_or(false))),
        ColumnData::Str(v) => match arr.data_type() {
            DataType::Utf8 => v.extend(arr.as_string::<i32>().iter().map(|s| s.unwrap_or("").to_string())),
            DataType::LargeUtf8 => v.extend(arr.as_string::<i64>().iter().map(|s| s.unwrap_or("").to_string())),
            DataType::Utf8View => v.extend(arr.as_string_view().iter().map(|s| s.unwrap_or("").to_string())),
            other => return Err(Mismatch::Unsupported(other.clone())),
        },
        ColumnData::Labels(keys, values) => append_labels(keys, values, arr)?,
        ColumnData::Char(_) | ColumnData::ConstStr(..) => {
            unreachable!("not produced by the reader")
        }
    }
    Ok(())
}

/// Appends a dictionary array's rows, merging its values into the column's (batches and
/// row groups each have their own dictionary).
fn append_labels(keys: &mut Vec<u16>, values: &mut Arc<[String]>, arr: &dyn Array) -> Result<(), Mismatch> {
    let DataType::Dictionary(..) = arr.data_type() else {
        return Err(Mismatch::Unsupported(arr.data_type().clone()));
    };
    let d = arr.as_dictionary::<UInt16Type>();
    let batch_values = d.values().as_string::<i32>();
    let mut all: Vec<String> = values.to_vec();
    let map: Vec<u16> = batch_values
        .iter()
        .map(|s| {
            let s = s.unwrap_or("");
            match all.iter().position(|v| v == s) {
                Some(i) => i as u16,
                None => {
                    all.push(s.to_string());
                    (all.len() - 1) as u16
                }
            }
        })
        .collect();
    if all.len() > u16::MAX as usize {
        return Err(Mismatch::Unsupported(arr.data_type().clone()));
    }
    keys.extend(d.keys().values().iter().map(|&k| map[k as usize]));
    if all.len() != values.len() {
        *values = Arc::from(all);
    }
    Ok(())
}
