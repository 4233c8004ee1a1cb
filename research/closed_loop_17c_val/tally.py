import json, collections, sys
rows=[json.loads(l) for l in open(sys.argv[1])]
t=collections.defaultdict(lambda:[0,0]); by=collections.defaultdict(dict)
for r in rows:
    t[(r['cell'],r['method'])][0]+=r['success']; t[(r['cell'],r['method'])][1]+=1; by[(r['cell'],r['seed'])][r['method']]=r['success']
methods=sorted({r['method'] for r in rows})
cells=sorted({r['cell'] for r in rows})
print("cell".ljust(30), *[m.rjust(10) for m in methods])
for c in cells: print(c.ljust(30), *[f"{t[(c,m)][0]}/{t[(c,m)][1]}".rjust(10) for m in methods])
print("all".ljust(30), *[f"{sum(t[(c,m)][0] for c in cells)}/{sum(t[(c,m)][1] for c in cells)}".rjust(10) for m in methods])
# paired vs base on complete seeds
for a in methods:
  for b in methods:
    if a<b:
      w=l=0
      for k,v in by.items():
        if a in v and b in v: w+= v[a] and not v[b]; l+= v[b] and not v[a]
      print(f"{a} vs {b}: {w}/{l}", end="; ")
print()
