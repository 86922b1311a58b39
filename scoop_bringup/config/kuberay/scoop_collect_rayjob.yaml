# A KubeRay RayJob that collects the paper-size offline database on a Kubernetes cluster with
# the same command as on a laptop (scoop_collect ... --address auto). Not a graph file: the
# bringup supervisor reads only config/*.yaml, not this folder.
#
# Needs: the KubeRay operator (ray.io/v1 CRDs); an image of this workspace built with
# tools/bootstrap.sh at /opt/scoop (the same Ray version, 2.61.0, as requirements/lock.txt); a
# ReadWriteMany PersistentVolumeClaim "scoop-data" mounted at /data on the head and on every
# worker, the shared file system the task files are written to and read back from.
#
#   kubectl apply -f scoop_bringup/config/kuberay/scoop_collect_rayjob.yaml
#   kubectl get rayjob scoop-collect-offline          # JOB STATUS: SUCCEEDED
#
# The head runs no task (num-cpus 0), so the actors (one per worker CPU) all run on workers.
# Every finished terrain is /data/db/offline/terrain_XXXX.parquet, renamed into place whole;
# a resubmitted job skips them. Copy the database back with any pod that mounts the claim,
# e.g. kubectl cp <pod>:/data/db/offline runs/db/offline. Swap the entrypoint for
# scoop_closed_loop --address auto --out /data/cl/cl (results in /data/cl/cl.{json,md}).
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: scoop-collect-offline
spec:
  entrypoint: >-
    bash -c 'source /opt/scoop/tools/env.sh &&
    scoop_collect --db offline --out /data/db/offline --scoops 100 --seed 0 --address auto'
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 600
  rayClusterSpec:
    rayVersion: "2.61.0"
    headGroupSpec:
      rayStartParams:
        num-cpus: "0"
        dashboard-host: "0.0.0.0"
      template:
        spec:
          containers:
            - name: ray-head
              image: scoop:dev
              resources:
                requests: {cpu: "1", memory: 4Gi}
                limits: {cpu: "2", memory: 8Gi}
              volumeMounts:
                - {name: scoop-data, mountPath: /data}
          volumes:
            - name: scoop-data
              persistentVolumeClaim: {claimName: scoop-data}
    workerGroupSpecs:
      - groupName: sim
        replicas: 8
        minReplicas: 1
        maxReplicas: 32
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: scoop:dev
                env:
                  - {name: MUJOCO_GL, value: egl}
                resources:
                  requests: {cpu: "4", memory: 8Gi}
                  limits: {cpu: "4", memory: 8Gi}
                volumeMounts:
                  - {name: scoop-data, mountPath: /data}
            volumes:
              - name: scoop-data
                persistentVolumeClaim: {claimName: scoop-data}
