//! A binary max-heap over items 0..n with updatable keys ("balance Heap" of Fig 3.2). Each
//! item is in the heap at most once, so updates cost O(log n) and the heap never fills with
//! stale entries.

#[derive(Debug)]
pub struct IndexedHeap {
    /// Heap order of items.
    items: Vec<u32>,
    /// Position of each item in `items`; `u32::MAX` when not in the heap.
    slot: Vec<u32>,
    key: Vec<f64>,
}

const ABSENT: u32 = u32::MAX;

impl IndexedHeap {
    /// Heap of all items `0..keys.len()` with the given keys.
    pub fn from_keys(keys: Vec<f64>) -> Self {
        let n = keys.len();
        let mut heap = Self {
            items: (0..n as u32).collect(),
            slot: (0..n as u32).collect(),
            key: keys,
        };
        for i in (0..n / 2).rev() {
            heap.sift_down(i);
        }
        heap
    }

    /// Removes and returns the item with the largest key (ties: any).
    pub fn pop(&mut self) -> Option<u32> {
        let top = *self.items.first()?;
        let last = self.items.len() - 1;
        self.swap(0, last);
        self.items.pop();
        self.slot[top as usize] = ABSENT;
        if !self.items.is_empty() {
            self.sift_down(0);
        }
        Some(top)
    }

    /// Changes the key of `item` if it is still in the heap.
    pub fn update(&mut self, item: u32, key: f64) {
        let i = self.slot[item as usize];
        if i == ABSENT {
            return;
        }
        let old = self.key[item as usize];
        self.key[item as usize] = key;
        if key > old {
            self.sift_up(i as usize);
        } else {
            self.sift_down(i as usize);
        }
    }

    fn less(&self, a: usize, b: usize) -> bool {
        // NaN keys sort lowest and never break the order.
        self.key[self.items[a] as usize]
            .total_cmp(&self.key[self.items[b] as usize])
            .is_lt()
    }

    fn swap(&mut self, a: usize, b: usize) {
        self.items.swap(a, b);
        self.slot[self.items[a] as usize] = a as u32;
        self.slot[self.items[b] as usize] = b as u32;
    }

    fn sift_up(&mut self, mut i: usize) {
        while i > 0 {
            let parent = (i - 1) / 2;
            if !self.less(parent, i) {
                break;
            }
            self.swap(parent, i);
            i = parent;
        }
    }

    fn sift_down(&mut self, mut i: usize) {
        loop {
            let (l, r) = (2 * i + 1, 2 * i + 2);
            let mut largest = i;
            if l < self.items.len() && self.less(largest, l) {
                largest = l;
            }
            if r < self.items.len() && self.less(largest, r) {
                largest = r;
            }
            if largest == i {
                return;
            }
            self.swap(i, largest);
            i = largest;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_key_order_after_updates() {
        let mut heap = IndexedHeap::from_keys(vec![0.5, 0.1, 0.9, 0.3, 0.7]);
        heap.update(1, 1.0);
        heap.update(2, 0.0);
        let order: Vec<u32> = std::iter::from_fn(|| heap.pop()).collect();
        assert_eq!(order, vec![1, 4, 0, 3, 2]);
        heap.update(3, 5.0); // absent: ignored
        assert_eq!(heap.pop(), None);
    }
}
