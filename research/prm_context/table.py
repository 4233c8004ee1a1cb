"""Share of the oracle's gain, PRM and consensus, per task and all, from prm-ranking's ranking.json files."""
import json, sys
for path in sys.argv[1:]:
    r = json.load(open(path))["results"]["dp"]
    row = lambda k: " / ".join(f"{100 * r[t][k]:+.0f}" for t in ("pick_place", "push_button", "stack_bowls", "all"))
    print(f"{path}: PRM {row('prm_share')}%  consensus {row('consensus_share')}%  Spearman {r['all']['prm_spearman']:.2f}"
          f"  top-1 {100 * r['all']['prm_top1']:.0f}%  ticks {r['all']['ticks']}")
