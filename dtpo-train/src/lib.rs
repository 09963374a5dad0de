//! Host-side training of decision-tree policies.
