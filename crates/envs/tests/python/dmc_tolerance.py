"""dm_control's own rewards.tolerance on the cases given as JSON on stdin.

Input: a list of {"bounds": [lo, hi], "margin": m, "sigmoid": name, "value_at_margin": v,
"xs": [...]} (infinite bounds as the strings "inf"/"-inf"). Output: for each case the values at
its xs, or {"error": message} where dm_control raises ValueError.
"""

import json
import sys

from dm_control.utils import rewards


def number(v):
    return float(v) if isinstance(v, str) else v


def main():
    out = []
    for case in json.load(sys.stdin):
        lo, hi = (number(b) for b in case["bounds"])
        try:
            values = [
                rewards.tolerance(
                    float(x),
                    bounds=(lo, hi),
                    margin=case["margin"],
                    sigmoid=case["sigmoid"],
                    value_at_margin=case["value_at_margin"],
                )
                for x in case["xs"]
            ]
            out.append(values)
        except ValueError as e:
            out.append({"error": str(e)})
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
