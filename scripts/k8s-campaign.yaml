# An edfj-mc campaign on Kubernetes: an Indexed Job runs one shard per pod, a second Job merges
# them. Pod k of the Indexed Job gets JOB_COMPLETION_INDEX=k from the Job controller; with
# EDFJ_SHARD_COUNT=S (equal to completions) `edfj-mc run` without --shard runs shard k of S, plants
# ⌊kN/S⌋..⌊(k+1)N/S⌋, into /results/paper-mc/shard-k on a volume every pod mounts.
#
# Before: build an image with the binary on PATH (e.g. COPY target/release/edfj-mc
# /usr/local/bin/ onto debian:bookworm-slim; the merge step needs /bin/sh), push it, set `image:`
# below, and store the scenario in a ConfigMap:
#
#   kubectl create configmap edfj-mc-scenario --from-file=scenarios/paper-mc.toml
#
# Then, in two steps (the labels pick the objects of each step from this file):
#
#   kubectl apply -f scripts/k8s-campaign.yaml -l edfj-mc/step=shards
#   kubectl wait --for=condition=complete job/edfj-mc-shards --timeout=24h
#   kubectl apply -f scripts/k8s-campaign.yaml -l edfj-mc/step=merge
#   kubectl wait --for=condition=complete job/edfj-mc-merge --timeout=1h
#
# The merge is a second Job applied once the first is complete (not an init container polling
# the volume: a Job's Complete condition is the one reliable signal that every index
# succeeded). Applied too early, `edfj-mc merge` refuses the missing shards (exit 2) and the
# merge Job fails without writing /results/paper-mc/merged; apply it again later.
#
# To change the number of shards, change completions, parallelism (or fewer, to run fewer pods
# at a time) and EDFJ_SHARD_COUNT together; the merge step finds the shards by their directory
# names, so give every campaign a fresh directory (here /results/paper-mc).
# A pod that is evicted, preempted or fails is recreated with the same index and `--resume`
# continues that shard's finished chunks (the chunk size does not depend on --threads, so a
# retry with another CPU count resumes too). Bad input (exit 2) fails the Job at once instead of retrying.
# podFailurePolicy needs Kubernetes ≥ 1.26; remove it on older clusters.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: edfj-mc-results
  labels:
    app.kubernetes.io/name: edfj-mc
    edfj-mc/step: shards
spec:
  # Every shard pod writes here at the same time, from any node: a ReadWriteMany volume (NFS,
  # CephFS, EFS, Filestore...). Set storageClassName to such a class of your cluster.
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: edfj-mc-shards
  labels:
    app.kubernetes.io/name: edfj-mc
    edfj-mc/step: shards
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 8
  podFailurePolicy:
    rules:
      - action: FailJob
        onExitCodes:
          containerName: edfj-mc
          operator: In
          values: [2]
      - action: Ignore
        onPodConditions:
          - type: DisruptionTarget
  template:
    metadata:
      labels:
        app.kubernetes.io/name: edfj-mc
    spec:
      restartPolicy: Never
      containers:
        - name: edfj-mc
          image: registry.example.com/edfj-mc:0.1.0
          env:
            - name: EDFJ_SHARD_COUNT
              value: "4"
          # Kubernetes expands $(JOB_COMPLETION_INDEX) (no shell needed).
          command: [edfj-mc]
          args:
            - run
            - /scenario/paper-mc.toml
            - --out
            - /results/paper-mc/shard-$(JOB_COMPLETION_INDEX)
            - --resume
            - --backend
            - cpu
            - --threads
            - "4"
            - --plants
            - "1000000"
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
            limits:
              cpu: "4"
              memory: 4Gi
          volumeMounts:
            - name: results
              mountPath: /results
            - name: scenario
              mountPath: /scenario
              readOnly: true
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: edfj-mc-results
        - name: scenario
          configMap:
            name: edfj-mc-scenario
---
apiVersion: batch/v1
kind: Job
metadata:
  name: edfj-mc-merge
  labels:
    app.kubernetes.io/name: edfj-mc
    edfj-mc/step: merge
spec:
  backoffLimit: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: edfj-mc
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.com/edfj-mc:0.1.0
          command:
            - /bin/sh
            - -c
            - exec edfj-mc merge /results/paper-mc/shard-* --out /results/paper-mc/merged
          resources:
            requests:
              cpu: "1"
              memory: 2Gi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: edfj-mc-results
