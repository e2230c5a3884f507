# One tile of an lpnn plan per index of an Indexed Job. Before applying, set:
#   completions: the number `lpnn tiles plan` printed (here 16);
#   parallelism: how many pods bake at once;
#   image: an image with lpnn and onnxruntime (deploy/Dockerfile);
#   the volume: storage that every pod and the merge see (ReadWriteMany), holding the scene,
#   the plan (/data/plan.json) and the tile folder (/data/tiles).
# Each pod reads its index from JOB_COMPLETION_INDEX. A failed index is retried on its own
# (backoffLimitPerIndex) and a retried or rerun tile that is already done is left as it is.
#
#   kubectl apply -f deploy/kubernetes/tiles-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/lpnn-tiles
#   kubectl apply -f deploy/kubernetes/merge-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: lpnn-tiles
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 8
  backoffLimitPerIndex: 3
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: tile
          image: lpnn:latest
          command: ["lpnn", "-q", "--threads", "2", "tiles", "bake",
                    "--plan", "/data/plan.json", "--out-dir", "/data/tiles"]
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: lpnn-data}
