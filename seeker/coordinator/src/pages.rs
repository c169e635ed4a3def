//! The bounds on a page of `Survivors` or `Results`: at most
//! [`MAX_PAGE_ROWS`] rows and about [`MAX_PAGE_BYTES`] encoded, whatever the
//! client asks, so that a page of rows of 60 metrics stays far inside the
//! 16 MiB message limit and a call holds the database for one short query.
//! A client reads everything by asking again after the last job id of each
//! page while `more` is set; a page of a running run is of its moment.

use prost::Message;

use seeker_store::StoredResult;

/// The most rows a page holds.
pub const MAX_PAGE_ROWS: u32 = 1000;

/// The encoded size past which a page stops taking rows: a quarter of the
/// 16 MiB message limit.
pub const MAX_PAGE_BYTES: usize = 4 * 1024 * 1024;

/// The rows to fetch for a request of `limit` (0 for the seeker's page).
pub fn rows(limit: u32) -> u32 {
    if limit == 0 {
        MAX_PAGE_ROWS
    } else {
        limit.min(MAX_PAGE_ROWS)
    }
}

/// The page of `rows` (fetched with `fetch` as the limit) as messages,
/// stopping before [`MAX_PAGE_BYTES`] (one row always goes, so the cursor
/// moves), and whether more may follow.
pub fn fill<M: Message>(
    rows: Vec<StoredResult>,
    fetch: u32,
    to_message: impl Fn(StoredResult) -> M,
) -> (Vec<M>, bool) {
    let full = rows.len() >= usize::try_from(fetch).unwrap_or(usize::MAX);
    let mut page = Vec::with_capacity(rows.len());
    let mut bytes = 0usize;
    for row in rows {
        let message = to_message(row);
        // A repeated field's element costs its length, its length's
        // varint and a tag byte.
        let len = message.encoded_len();
        let cost = len + prost::length_delimiter_len(len) + 1;
        if !page.is_empty() && bytes + cost > MAX_PAGE_BYTES {
            return (page, true);
        }
        bytes += cost;
        page.push(message);
    }
    (page, full)
}
