# A graspgen batch as a Kubernetes Indexed Job (issue 22): pod I of N runs
# shard I/N (JOB_COMPLETION_INDEX) into a shared volume; the merge Job runs
# after it (kubectl wait --for=condition=complete job/graspgen, then apply
# the second document, or let your workflow engine order them).
# Image: any image with the aerograsp binary on PATH and the meshes under
# /data/meshes on the shared claim `aerograsp-data`.
apiVersion: batch/v1
kind: Job
metadata:
  name: graspgen
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: graspgen
          image: aerograsp:latest
          command: ["sh", "-c"]
          args:
            - >-
              aerograsp graspgen /data/meshes --resolution 0.002 --db /data/grasp-db
              --shard "${JOB_COMPLETION_INDEX}/4" --json
          resources:
            requests: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: aerograsp-data}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: graspgen-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: aerograsp:latest
          command: ["sh", "-c"]
          args:
            - aerograsp merge /data/grasp-db/manifest-*-of-4.json --out /data/grasp-db/manifest.json --json
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: aerograsp-data}
