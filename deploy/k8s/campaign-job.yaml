# A ttfs campaign on Kubernetes: an Indexed Job runs one shard per completion index into a
# shared volume, and a merge Job waits for every shard and merges them.
#
#   podman build -f deploy/Containerfile -t REGISTRY/ttfs:latest . && podman push REGISTRY/ttfs:latest
#   (set the image below), then:
#   kubectl apply -f deploy/k8s/campaign-job.yaml
#   kubectl wait --for=condition=complete job/ttfs-campaign-merge --timeout=1h
#
# plant-sim reads the shard from JOB_COMPLETION_INDEX and --shard-count (= completions). The
# volume needs ReadWriteMany (every shard's pod writes to it); results: /results/merged.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: ttfs-campaign-results
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: ttfs-campaign
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: ttfs:latest
          command: ["sh", "-c"]
          args:
            - >-
              plant-sim campaign run --spec campaigns/dispersed.toml
              --out /results/shard-$JOB_COMPLETION_INDEX --shard-count 8 --jobs 2
          resources:
            requests: {cpu: "2", memory: 256Mi}
            limits: {cpu: "2", memory: 512Mi}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: ttfs-campaign-results}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: ttfs-campaign-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: ttfs:latest
          command: ["sh", "-c"]
          # A shard writes summary.json after samples.jsonl and campaign.json: 8 of them, 8 complete shards.
          args:
            - >-
              until [ "$(ls /results/shard-*/summary.json 2>/dev/null | wc -l)" -ge 8 ]; do sleep 10; done;
              plant-sim campaign merge --out /results/merged /results/shard-*
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: ttfs-campaign-results}
