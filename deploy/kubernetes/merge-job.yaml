# The merge of an lpnn plan's tiles into one layout: apply it once job/lpnn-tiles is complete
# (kubectl wait --for=condition=complete job/lpnn-tiles). It refuses, listing them, tiles that
# are missing or of another plan. Drop "--eval" to skip measuring the whole world.
apiVersion: batch/v1
kind: Job
metadata:
  name: lpnn-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: lpnn:latest
          command: ["lpnn", "-q", "tiles", "merge", "--plan", "/data/plan.json",
                    "--in", "/data/tiles", "--out", "/data/layout.glb", "--eval"]
          resources:
            requests: {cpu: "2", memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: lpnn-data}
