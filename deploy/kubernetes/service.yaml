apiVersion: v1
kind: Service
metadata:
  name: gnpn
  labels:
    app.kubernetes.io/name: gnpn
    app.kubernetes.io/component: api
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: gnpn
    app.kubernetes.io/component: api
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
