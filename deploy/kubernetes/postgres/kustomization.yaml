# A kustomize Component: the replicas share one job queue in PostgreSQL. A job submitted to
# any pod runs on exactly one, survives pod rescheduling, and GET/DELETE /jobs/{id} work on
# every pod. The schema is created (and migrated) by the first pod that starts.
#   kubectl create secret generic gnpn-job-store \
#       --from-literal=url='postgresql://gnpn:<password>@<host>:5432/gnpn'
# then either enable it here (in deploy/kubernetes: `kustomize edit add component postgres`)
# or use it from an overlay of your own:
#   resources: [<repository>/deploy/kubernetes]
#   components: [<repository>/deploy/kubernetes/postgres]
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
patches:
  - path: job-store.yaml
    target:
      group: apps
      version: v1
      kind: Deployment
      name: gnpn
