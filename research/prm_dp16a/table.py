import json, sys, glob, os
for f in sorted(glob.glob("rank/*/ranking.json")) + sys.argv[1:]:
    r = json.load(open(f))["results"]["dp"]
    t = ["pick_place", "push_button", "stack_bowls", "all"]
    print(f"{f.split('/')[-2]:28s} PRM " + " / ".join(f"{100*r[k]['prm_share']:+.0f}" for k in t)
          + "   cons " + " / ".join(f"{100*r[k]['consensus_share']:+.0f}" for k in t)
          + f"   sp {r['all']['prm_spearman']:.2f} top1 {r['all']['prm_top1']:.2f} ticks {r['all']['ticks']}")
