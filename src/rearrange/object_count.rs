//! The number of objects a keypoint → object map names.
//!
//! Every room that splits the concatenated keypoints by object (the
//! planner's proposals and hulls, the contact check, the cost floor, the
//! motion of a push) holds `object_of[j]`, the object of keypoint `j`, with
//! objects numbered `0..n`.

/// `n` for objects numbered `0..n`: one more than the largest entry of
/// `object_of`, 0 when it is empty.
pub(crate) fn object_count(object_of: &[usize]) -> usize {
    object_of.iter().copied().max().map_or(0, |m| m + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_count_is_one_past_the_largest_object() {
        assert_eq!(object_count(&[]), 0);
        assert_eq!(object_count(&[0, 0, 0]), 1);
        assert_eq!(object_count(&[2, 0, 2]), 3);
    }
}
