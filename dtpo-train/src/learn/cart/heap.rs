//! The frontier of the best-first builder: a binary max-heap on `improvement` that moves
//! elements exactly as libstdc++'s `std::push_heap` / `std::pop_heap` do (sklearn's
//! `BestFirstTreeBuilder` uses those with `a.improvement < b.improvement`), so records with
//! equal improvement come out in the same order as in sklearn.

/// Something with a priority.
pub(super) trait Keyed: Copy {
    fn key(&self) -> f64;
}

#[inline]
fn less<T: Keyed>(a: &T, b: &T) -> bool {
    a.key() < b.key()
}

/// libstdc++ `__push_heap`: move `value` up from `hole` (not above `top`).
fn sift_up<T: Keyed>(heap: &mut [T], mut hole: usize, top: usize, value: T) {
    while hole > top {
        let parent = (hole - 1) / 2;
        if !less(&heap[parent], &value) {
            break;
        }
        heap[hole] = heap[parent];
        hole = parent;
    }
    heap[hole] = value;
}

/// libstdc++ `__adjust_heap` on `heap[..len]` starting at `hole`.
fn adjust<T: Keyed>(heap: &mut [T], mut hole: usize, len: usize, value: T) {
    let top = hole;
    let mut second = hole;
    while len >= 1 && second < (len - 1) / 2 {
        second = 2 * (second + 1);
        if less(&heap[second], &heap[second - 1]) {
            second -= 1;
        }
        heap[hole] = heap[second];
        hole = second;
    }
    if len & 1 == 0 && len >= 2 && second == (len - 2) / 2 {
        second = 2 * (second + 1);
        heap[hole] = heap[second - 1];
        hole = second - 1;
    }
    sift_up(heap, hole, top, value);
}

/// `v.push_back(x); std::push_heap(v.begin(), v.end(), less)`.
pub(super) fn push<T: Keyed>(heap: &mut Vec<T>, value: T) {
    heap.push(value);
    let last = heap.len() - 1;
    sift_up(heap, last, 0, value);
}

/// `std::pop_heap(v.begin(), v.end(), less); x = v.back(); v.pop_back()`.
pub(super) fn pop<T: Keyed>(heap: &mut Vec<T>) -> Option<T> {
    let n = heap.len();
    if n > 1 {
        let last = n - 1;
        let value = heap[last];
        heap[last] = heap[0];
        adjust(&mut heap[..last], 0, last, value);
    }
    heap.pop()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Copy, Debug, PartialEq)]
    struct R(f64, u32);
    impl Keyed for R {
        fn key(&self) -> f64 {
            self.0
        }
    }

    #[test]
    fn pops_in_decreasing_order() {
        let mut h = Vec::new();
        for (i, k) in [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0, 5.0, 3.0]
            .into_iter()
            .enumerate()
        {
            push(&mut h, R(k, i as u32));
        }
        let mut out = Vec::new();
        while let Some(r) = pop(&mut h) {
            out.push(r.0);
        }
        assert_eq!(out, vec![9.0, 6.0, 5.0, 5.0, 4.0, 3.0, 3.0, 2.0, 1.0, 1.0]);
    }

    #[test]
    fn tie_order_matches_libstdcxx() {
        // With all keys equal, libstdc++ push_heap never moves anything, and pop_heap
        // swaps the last element to the front and then sifts it down to the end of the
        // "larger child" path, picking the left child on ties (comp(right, left) false
        // => keep right, i.e. second child index 2(h+1)).  Pops for 5 equal records
        // 0..5: [0,1,2,3,4] -> pop 0, v=4 goes in hole: hole 0 -> child 2 -> ... .
        let mut h = Vec::new();
        for i in 0..5u32 {
            push(&mut h, R(0.0, i));
        }
        let mut out = Vec::new();
        while let Some(r) = pop(&mut h) {
            out.push(r.1);
        }
        // Computed by hand from the libstdc++ algorithm:
        // [0,1,2,3,4]: pop 0; len 4, value 4: hole0 -> second=2 (since !(h[2]<h[1])), h=[2,1,_,3],
        //   second(2) >= (4-1)/2=1 stop; len even and second == (4-2)/2=1? no (2). sift_up(4) at 2:
        //   parent 0 not less -> h=[2,1,4,3].
        // pop 2; len 3, value 3: second=2 -> h[0]=4, hole 2; 2 >= 1 stop; len odd. h=[4,1,3].
        // pop 4; len 2, value 3: loop: second < 0? no; len even, second==0 -> second=2, h[0]=h[1]=1,
        //   hole 1; h=[1,3].
        // pop 1; len 1 value 3: h=[3]. pop 3.
        assert_eq!(out, vec![0, 2, 4, 1, 3]);
    }

    #[test]
    fn interleaved_push_pop_matches_libstdcxx() {
        // Reference sequence printed by a C++ program using std::push_heap/std::pop_heap
        // (libstdc++): push keys[i]; after every third push, pop once; then drain.
        let keys = [1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 1.0, 3.0, 3.0, 0.0, 1.0, 2.0];
        let mut h = Vec::new();
        let mut out = Vec::new();
        for (i, &k) in keys.iter().enumerate() {
            push(&mut h, R(k, i as u32));
            if i % 3 == 2 {
                out.push(pop(&mut h).unwrap().1);
            }
        }
        while let Some(r) = pop(&mut h) {
            out.push(r.1);
        }
        assert_eq!(out, vec![1, 3, 7, 8, 5, 11, 0, 2, 6, 4, 10, 9]);
    }
}
