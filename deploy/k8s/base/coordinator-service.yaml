# `pco-coordinator`: the API for users and the address workers register with
# (http://pco-coordinator:8080 inside the namespace). Only a ready coordinator gets traffic.
apiVersion: v1
kind: Service
metadata:
  name: pco-coordinator
  labels:
    app.kubernetes.io/name: pco
    app.kubernetes.io/component: coordinator
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: pco
    app.kubernetes.io/component: coordinator
  ports:
    - name: http
      port: 8080
      targetPort: http
---
# The StatefulSet's governing (headless) Service: a stable DNS name for the pod.
apiVersion: v1
kind: Service
metadata:
  name: pco-coordinator-headless
  labels:
    app.kubernetes.io/name: pco
    app.kubernetes.io/component: coordinator
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: pco
    app.kubernetes.io/component: coordinator
  ports:
    - name: http
      port: 8080
      targetPort: http
