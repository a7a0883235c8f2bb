//! Segmentation: threshold masks, 8-connected components, dilation.

/// Pixel indices of each 8-connected component of `mask` (row-major, `nx` columns).
pub fn components(mask: &[bool], nx: usize, ny: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        let (mut stack, mut comp) = (vec![start], Vec::new());
        while let Some(i) = stack.pop() {
            comp.push(i);
            for j in neighbours(i, nx, ny, 1) {
                if mask[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        out.push(comp);
    }
    out
}

/// Indices within Chebyshev distance `r` of pixel `i` (itself included).
pub fn neighbours(i: usize, nx: usize, ny: usize, r: usize) -> impl Iterator<Item = usize> {
    let (c, row) = ((i % nx) as isize, (i / nx) as isize);
    let r = r as isize;
    (-r..=r)
        .flat_map(move |dy| (-r..=r).map(move |dx| (c + dx, row + dy)))
        .filter_map(move |(x, y)| (x >= 0 && y >= 0 && (x as usize) < nx && (y as usize) < ny).then_some(y as usize * nx + x as usize))
}

/// The mask grown by `r` pixels.
pub fn dilate(mask: &[bool], nx: usize, ny: usize, r: usize) -> Vec<bool> {
    let mut out = mask.to_vec();
    for i in (0..mask.len()).filter(|&i| mask[i]) {
        for j in neighbours(i, nx, ny, r) {
            out[j] = true;
        }
    }
    out
}

/// True when a pixel of the component lies on the frame border.
pub fn touches_border(comp: &[usize], nx: usize, ny: usize) -> bool {
    comp.iter().any(|&i| i % nx == 0 || i % nx == nx - 1 || i / nx == 0 || i / nx == ny - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_pixels_connect_and_separate_blobs_do_not() {
        let (nx, ny) = (5, 4);
        let mut mask = vec![false; nx * ny];
        for i in [0, 6, 12, 4, 9] {
            mask[i] = true;
        }
        let mut sizes: Vec<usize> = components(&mask, nx, ny).iter().map(Vec::len).collect();
        sizes.sort();
        assert_eq!(sizes, vec![2, 3]);
    }
}
