#!/usr/bin/env python3
"""Latency of fly's emergency stop from outside, per channel (BENCHMARKS.md,
issue 24): starts `aerograsp fly --realtime 1 --estop-from CHANNEL --json`
on clamp_hover.toml, sends the stop about 3 s in, reads external_stop.

  python3 tools/estop_latency.py [path/to/aerograsp]
"""
import subprocess, json, time, os, socket, signal, sys
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
B = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "aerograsp")
res={}
for ch in ['SIGINT','SIGTERM','udp','stdin','file']:
    for rep in range(5):
        spec={'SIGINT':'signals','SIGTERM':'signals','udp':'udp:127.0.0.1:0','stdin':'stdin','file':'file:/tmp/lat.stop'}[ch]
        if os.path.exists('/tmp/lat.stop'): os.remove('/tmp/lat.stop')
        p=subprocess.Popen([B,'fly','--scenario',os.path.join(ROOT, 'datasets/scenarios/clamp_hover.toml'),'--vision','model','--seed',str(2+rep),'--realtime','1','--estop-from',spec,'--json'],stdin=subprocess.PIPE,stdout=subprocess.PIPE,stderr=subprocess.PIPE,text=True)
        port=None
        if ch=='udp':
            l=p.stderr.readline(); port=int(l.rsplit(':',1)[1])
        time.sleep(3.0+0.37*rep)
        if ch=='SIGINT': p.send_signal(signal.SIGINT)
        elif ch=='SIGTERM': p.send_signal(signal.SIGTERM)
        elif ch=='udp':
            s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM); s.sendto(b'estop',('127.0.0.1',port))
        elif ch=='stdin': p.stdin.write('estop\n'); p.stdin.flush()
        else: open('/tmp/lat.stop','w').close()
        out,err=p.communicate(timeout=60)
        x=json.loads(out)['first_run']['external_stop']
        res.setdefault(ch,[]).append((x['latency_ms'],x['tick_period_ms'],x['global'],x['planner']))
for ch,v in res.items():
    l=sorted(a for a,_,_,_ in v)
    print(ch, 'latency ms min %.3f median %.3f max %.3f'%(l[0],l[len(l)//2],l[-1]), 'tick', v[0][1], [ (g,pl) for _,_,g,pl in v])
