"""emlearn's C for a dtpo tree, for the comparison figures of scripts/cortex-m.sh.

Usage: python emlearn_c.py EMLEARN_TREE_JSON OUT_DIR

EMLEARN_TREE_JSON is written by the host tool (`cortex_m prepare-figures`): the tree in
preorder, {"n_features": n, "int16_scales": [s_f, ...], "nodes": [{"feature", "threshold",
"left", "right"} | {"leaf": id, "value": mean]}. emlearn converts scikit-learn estimators, so
this builds a DecisionTreeRegressor whose `tree_` holds exactly that structure (thresholds as the
f32 values widened to double, as dtpo compares them) and lets emlearn 0.23 generate its "inline"
C, four ways:

  float.h       float features, leaves return the tree's leaf means  (size, instructions)
  float_ids.h   float features, leaves return the dtpo leaf id       (wrong decisions)
  int16.h       int16 features x * s_f, thresholds t * s_f           (size, instructions)
  int16_ids.h   the same, leaves return the leaf id                  (wrong decisions)

The id variants have the same comparisons as the others (emlearn writes each threshold the same
way whatever the leaves hold), so their decisions are the measured ones. Nothing here is
committed: the C is produced by emlearn itself on every run.
"""

import json
import os
import sys

import emlearn
import numpy as np
from sklearn.tree import DecisionTreeRegressor
from sklearn.tree._tree import Tree


def regressor(tree, leaf_values, threshold_scale):
    nodes = tree["nodes"]
    n_features = tree["n_features"]
    model = DecisionTreeRegressor(max_depth=1)
    # Any fit gives a tree_ of the right class and dtypes; its contents are replaced below.
    model.fit(np.zeros((2, n_features)), np.array([0.0, 1.0]))
    state = model.tree_.__getstate__()
    records = np.zeros(len(nodes), dtype=state["nodes"].dtype)
    values = np.zeros((len(nodes), 1, 1))
    depth = [0] * len(nodes)
    for i, node in enumerate(nodes):
        rec = records[i]
        if "leaf" in node:
            rec["left_child"] = rec["right_child"] = -1
            rec["feature"] = -2
            rec["threshold"] = -2.0
            values[i, 0, 0] = leaf_values(node)
        else:
            rec["left_child"], rec["right_child"] = node["left"], node["right"]
            rec["feature"] = node["feature"]
            rec["threshold"] = node["threshold"] * threshold_scale[node["feature"]]
            depth[node["left"]] = depth[node["right"]] = depth[i] + 1
        rec["n_node_samples"] = 1
        rec["weighted_n_node_samples"] = 1.0
    state["nodes"] = records
    state["values"] = values
    state["node_count"] = len(nodes)
    state["max_depth"] = max(depth)
    # A fresh Tree: scikit-learn's __setstate__ only grows storage it has not allocated yet
    # (on the fitted tree it would copy past the end of its arrays).
    fresh = Tree(n_features, np.array([1], dtype=np.intp), 1)
    fresh.__setstate__(state)
    model.tree_ = fresh
    return model


def main():
    tree_path, out_dir = sys.argv[1], sys.argv[2]
    with open(tree_path) as f:
        tree = json.load(f)
    unit = [1.0] * tree["n_features"]
    scales = tree["int16_scales"]
    variants = {
        "float": ("float", lambda n: n["value"], unit),
        "float_ids": ("float", lambda n: float(n["leaf"]), unit),
        "int16": ("int16_t", lambda n: n["value"], scales),
        "int16_ids": ("int16_t", lambda n: float(n["leaf"]), scales),
    }
    os.makedirs(out_dir, exist_ok=True)
    for name, (dtype, leaf_values, threshold_scale) in variants.items():
        model = regressor(tree, leaf_values, threshold_scale)
        c = emlearn.convert(model, method="inline", dtype=dtype)
        c.save(name="dtpo_em", file=os.path.join(out_dir, name + ".h"))
    print(emlearn.includedir)


if __name__ == "__main__":
    main()
