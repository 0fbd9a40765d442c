//! What the `las` and `laz` crates trust in a file, checked before they see it (each found by
//! fuzzing): `las` sizes an extended VLR's buffer from its 64-bit length before reading it,
//! `laz` panics on a LASzip record that lists no items and sizes its chunk table from a count
//! in the file before reading an entry. Anything this look does not understand is left for
//! the reader to report.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use super::ImportError;
use super::text::malformed;

/// The LASzip VLR: its user id and record id.
const LASZIP_USER_ID: &[u8] = b"laszip encoded";
const LASZIP_RECORD_ID: u16 = 22204;
/// Bytes of the LASzip record before its item list, and per item.
const LASZIP_FIXED_BYTES: usize = 34;
const LASZIP_ITEM_BYTES: usize = 6;

pub(super) fn check(path: &Path, file_bytes: u64) -> Result<(), ImportError> {
    let Ok(file) = File::open(path) else {
        return Ok(());
    };
    let mut read = BufReader::new(file);
    let Ok(header) = las::raw::Header::read_from(&mut read) else {
        return Ok(());
    };
    check_evlrs(path, &mut read, &header, file_bytes)?;
    // A LAZ writer sets the top bits of the point format.
    if header.point_data_record_format & 0xc0 == 0 {
        return Ok(());
    }
    check_items(path, &mut read, &header, file_bytes)?;
    check_chunk_count(path, &mut read, &header, file_bytes)
}

/// The file's error, worded as the reader's own refusals are.
fn refuse(path: &Path, file_bytes: u64, detail: String) -> ImportError {
    malformed(
        path,
        format!("cannot open a {file_bytes}-byte file: {detail}"),
    )
}

/// Bytes of an extended VLR's header; its payload length is the u64 at byte 20.
const EVLR_HEADER_BYTES: u64 = 60;
const EVLR_LENGTH_AT: usize = 20;

/// Every extended VLR (LAS 1.4) must fit in the file.
fn check_evlrs(
    path: &Path,
    read: &mut BufReader<File>,
    header: &las::raw::Header,
    file_bytes: u64,
) -> Result<(), ImportError> {
    let Some(evlr) = &header.evlr else {
        return Ok(());
    };
    let mut at = evlr.start_of_first_evlr;
    for index in 0..evlr.number_of_evlrs {
        let mut head = [0u8; EVLR_HEADER_BYTES as usize];
        if read.seek(SeekFrom::Start(at)).is_err() || read.read_exact(&mut head).is_err() {
            return Err(refuse(
                path,
                file_bytes,
                format!(
                    "extended VLR {index} of {} would start at byte {at}, past the end of the \
                     {file_bytes}-byte file",
                    evlr.number_of_evlrs
                ),
            ));
        }
        let mut length = [0u8; 8];
        length.copy_from_slice(&head[EVLR_LENGTH_AT..EVLR_LENGTH_AT + 8]);
        let length = u64::from_le_bytes(length);
        let end = at.saturating_add(EVLR_HEADER_BYTES).saturating_add(length);
        if end > file_bytes {
            return Err(refuse(
                path,
                file_bytes,
                format!(
                    "extended VLR {index} claims {length} bytes, more than the {file_bytes}-byte \
                     file holds"
                ),
            ));
        }
        at = end;
    }
    Ok(())
}

/// The LASzip record must list at least one item, in exactly the bytes it has.
fn check_items(
    path: &Path,
    read: &mut BufReader<File>,
    header: &las::raw::Header,
    file_bytes: u64,
) -> Result<(), ImportError> {
    if read
        .seek(SeekFrom::Start(u64::from(header.header_size)))
        .is_err()
    {
        return Ok(());
    }
    for _ in 0..header.number_of_variable_length_records {
        let Ok(vlr) = las::raw::Vlr::read_from(&mut *read, false) else {
            return Ok(());
        };
        if vlr.record_id != LASZIP_RECORD_ID || !vlr.user_id.starts_with(LASZIP_USER_ID) {
            continue;
        }
        let items = vlr
            .data
            .get(LASZIP_FIXED_BYTES - 2..LASZIP_FIXED_BYTES)
            .map(|b| usize::from(u16::from_le_bytes([b[0], b[1]])));
        return match items {
            Some(n) if n > 0 && vlr.data.len() == LASZIP_FIXED_BYTES + n * LASZIP_ITEM_BYTES => {
                Ok(())
            }
            _ => Err(refuse(
                path,
                file_bytes,
                format!(
                    "the LASzip record ({} bytes) lists no compressed items or not in the bytes \
                     it has",
                    vlr.data.len()
                ),
            )),
        };
    }
    Ok(())
}

/// A chunk takes at least one byte of the file, so a chunk count above the file's size is
/// forged.
fn check_chunk_count(
    path: &Path,
    read: &mut BufReader<File>,
    header: &las::raw::Header,
    file_bytes: u64,
) -> Result<(), ImportError> {
    let mut word = [0u8; 8];
    let mut read_i64_at = |from: SeekFrom| -> Option<i64> {
        read.seek(from).ok()?;
        read.read_exact(&mut word).ok()?;
        Some(i64::from_le_bytes(word))
    };
    let Some(mut table_at) = read_i64_at(SeekFrom::Start(u64::from(header.offset_to_point_data)))
    else {
        return Ok(());
    };
    // A writer that could not seek back leaves −1 and puts the offset in the last 8 bytes.
    if table_at == -1 {
        let Some(at) = read_i64_at(SeekFrom::End(-8)) else {
            return Ok(());
        };
        table_at = at;
    }
    let Ok(table_at) = u64::try_from(table_at) else {
        return Ok(());
    };
    // The table starts with its version (u32), then the number of chunks (u32).
    let Some(table) = read_i64_at(SeekFrom::Start(table_at)) else {
        return Ok(());
    };
    let chunks = (table as u64) >> 32;
    if chunks > file_bytes {
        return Err(refuse(
            path,
            file_bytes,
            format!(
                "LAZ chunk table claims {chunks} chunks, more than the {file_bytes}-byte file \
                 could hold"
            ),
        ));
    }
    Ok(())
}
