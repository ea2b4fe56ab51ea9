//! How the chunked inference forward splits a batch: chunks of whole
//! consecutive scenes sized to stay in a core's L2 (see the module docs of
//! [`crate::network`]).

use crate::graph::GraphBatch;

/// The working set a chunk of the chunked inference forward aims at, in
/// bytes: `4·H·(E_c + CHUNK_NODE_ARRAYS·N_c)` for `E_c` edges and `N_c`
/// nodes (a chunk is at least one scene, whatever its size).
pub(super) const CHUNK_BYTES: usize = 768 * 1024;
/// The node arrays of `N_c × H` floats a chunk keeps, for sizing it: two
/// encoder layers, `c_part`, `h` twice, `proj_r`, `proj_s`, `agg`, `q`, the
/// decoder's hidden layer.
pub(super) const CHUNK_NODE_ARRAYS: usize = 10;

/// Splits `batch` into chunks of whole consecutive scenes for the chunked
/// inference forward, as node ranges in `chunks`, each of about
/// [`CHUNK_BYTES`] of working set for hidden width `h`. A chunk has at least
/// two nodes and never exactly one edge, unless it is the whole batch (faer's
/// one-row products sum in another order than its many-row ones). Returns
/// false, leaving the whole-batch path to run, when the batch lacks that
/// structure: no scenes, scene or receiver ranges out of order, or an edge
/// whose sender lies outside its receiver's scene.
pub(super) fn plan_chunks(batch: &GraphBatch, h: usize, chunks: &mut Vec<(usize, usize)>) -> bool {
    chunks.clear();
    let (n, e) = (batch.num_nodes(), batch.num_edges());
    let (ss, rs) = (&batch.scene_start, &batch.recv_start);
    let ordered = |v: &[usize]| v.windows(2).all(|w| w[0] <= w[1]);
    if ss.len() < 2 || ss.first() != Some(&0) || ss.last() != Some(&n) || !ordered(ss) {
        return false;
    }
    if rs.first() != Some(&0) || rs.get(n).map(|&x| x as usize) != Some(e) || rs.windows(2).any(|w| w[0] > w[1]) {
        return false;
    }
    for w in ss.windows(2) {
        let (s0, s1) = (w[0], w[1]);
        if batch.senders[rs[s0] as usize..rs[s1] as usize].iter().any(|&s| !(s0..s1).contains(&(s as usize))) {
            return false;
        }
    }
    let edges = |n0: usize, n1: usize| (rs[n1] - rs[n0]) as usize;
    let bytes = |n0: usize, n1: usize| 4 * h * (edges(n0, n1) + CHUNK_NODE_ARRAYS * (n1 - n0));
    let whole_rows = |n0: usize, n1: usize| n1 - n0 >= 2 && edges(n0, n1) != 1;
    let (mut start, mut end) = (0, 0);
    for &s1 in &ss[1..] {
        if end > start && bytes(start, s1) > CHUNK_BYTES && whole_rows(start, end) {
            chunks.push((start, end));
            start = end;
        }
        end = s1;
    }
    chunks.push((start, end));
    // A last chunk short of rows joins the ones before until it is not.
    while chunks.len() > 1 && chunks.last().is_some_and(|&(a, b)| !whole_rows(a, b)) {
        if let Some((_, b)) = chunks.pop()
            && let Some(prev) = chunks.last_mut()
        {
            prev.1 = b;
        }
    }
    true
}
