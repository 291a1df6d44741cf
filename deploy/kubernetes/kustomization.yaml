# kubectl apply -k deploy/kubernetes  (set the image you pushed below, or with
# `kustomize edit set image gnpn=<your-registry>/gnpn:<tag>`)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
images:
  - name: gnpn
    newTag: latest
