//==============================================================================
// mkcase3d.cpp - initial particles of the 3D Lobovsky dam break for
// DualSPHysics 5.4, written without GenCase (closed source).
//
// Writes DIR/NAME.bi4, the solver's initial particle file, with DualSPHysics'
// own JPartDataBi4 class (the native format GenCase writes), and
// DIR/NAME_case.txt (key=value: counts, geometry, derived constants), from
// which mkxml3d.py writes the <particles> and <constants> of DIR/NAME.xml.
//
// Axes are DualSPHysics's: x along the tank, y across it (the breadth), z up.
//
// Tank: inner length L (default 1.61 m), wall height Hw (0.6 m), breadth B
// (0.15 m); one layer of fixed DBC particles (mkbound 0) on five sides: the bed
// z = 0, the upstream wall x = 0, the downstream wall x = xr, and the two side
// walls y = y0 and y = y1; no lid. Nodes on the bed and the walls are spaced
// dp, from x = 0, z = 0 and y = y0.
//   - Downstream wall: x = L exactly ("-rightwall:exact", the default; off the
//     dp lattice where L/dp is not a whole number, bed nodes closer than dp/2
//     to it are dropped) or x = round(L/dp)*dp ("-rightwall:lattice").
//   - Side walls, "-sides:column" (the default): the column holds
//     ny = round(B/dp) fluid rows across (half to even), at spacing dp, centred on the tank's
//     mid-plane y = B/2; the side walls are the next lattice rows beyond them,
//     y0 = B/2 - (ny+1)*dp/2 and y1 = B/2 + (ny+1)*dp/2 (-dp/2 and B + dp/2
//     where B/dp is a whole number). Each wall particle is then dp from the
//     fluid's outer rows, as on the bed and the upstream wall, and the column
//     holds B/dp rows of volume dp^3: its mass is that of the 0.6 x 0.3 x 0.15 m
//     column, and the fluid rows across are those of taichi_sph's lattice.
//     "-sides:tank": the side walls at y = 0 and y = B exactly, what GenCase
//     makes of a <drawbox> of breadth B whose faces overwrite the fluid box:
//     fluid rows y = dp, 2 dp, ... up to B - dp/2 (B/dp - 1 rows where B/dp
//     is whole), one row less than the column's breadth holds.
// Fluid (mkfluid 0): x = dp..W, z = dp..H (GenCase's lattice for a fluid box
// drawn from the corner where the bed and the upstream wall overwrite the
// nodes x = 0 and z = 0; W/dp x H/dp nodes), across the fluid rows above.
// Defaults: W = 0.6, H = 0.3 (Lobovsky et al. 2014, H = 300 mm).
//
// Initial density: fluid rho = rho0*(1 + rho0*g*(ztop - z)/B)^(1/gamma),
// ztop = the highest fluid node (GenCase's <rhopgradient value="2"/>, the
// inverse of Tait's equation with p = rho0*g*depth); boundary rho = rho0.
// Constants, GenCase's rules for 3D: h = coefh*sqrt(3*dp^2),
// c0 = coefsound*sqrt(g*hswl), B = c0^2*rho0/gamma, mass = rho0*dp^3.
//
// Usage: mkcase3d -dp:0.01 [-dir:DIR] [-name:Lob3D] [options]   (see Usage())
//==============================================================================

#include "JPartDataBi4.h"
#include "Functions.h"
#include "TypesDef.h"
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <cmath>
#include <string>
#include <vector>
#include <stdexcept>

using namespace std;

namespace {

void Usage(){
  printf("mkcase3d: the initial particles (CASE.bi4) of a 3D Lobovsky dam break for\n");
  printf("          DualSPHysics 5.4, and CASE_case.txt for mkxml3d.py.\n\n");
  printf("Usage: mkcase3d -dp:<m> [options]\n");
  printf("  -dp:<m>                 particle spacing (required)\n");
  printf("  -dir:<dir>              output directory (default .)\n");
  printf("  -name:<case>            case name (default Lob3D)\n");
  printf("  -tank:<L>:<Hw>:<B>      inner length, wall height, breadth (default 1.61:0.6:0.15)\n");
  printf("  -column:<W>:<H>         water column length and height; it spans the breadth\n");
  printf("                          (default 0.6:0.3)\n");
  printf("  -sides:column|tank      side walls one spacing beyond the round(B/dp) fluid rows\n");
  printf("                          centred in the breadth (default), or at y=0 and y=B\n");
  printf("  -rightwall:exact|lattice  downstream wall at x=L (default) or round(L/dp)*dp\n");
  printf("  -rho0:<v>               reference density (default 1000)\n");
  printf("  -gamma:<v>              Tait exponent (default 7)\n");
  printf("  -g:<v>                  |gravity| (default 9.81)\n");
  printf("  -coefsound:<v>          c0 = coefsound*sqrt(g*hswl) (default 20)\n");
  printf("  -hswl:<v>               still water level for c0 (default 0.3)\n");
  printf("  -coefh:<v>              h = coefh*sqrt(3)*dp (default 1.0)\n");
}

bool ArgVal(const char* arg,const char* key,string& val){
  const size_t n=strlen(key);
  if(strncmp(arg,key,n)==0 && arg[n]==':'){ val=string(arg+n+1); return(true); }
  return(false);
}

double ToDouble(const string& s,const char* what){
  char* end=NULL;
  const double v=strtod(s.c_str(),&end);
  if(end==s.c_str() || *end!='\0')throw runtime_error(string("invalid number for ")+what+": '"+s+"'");
  return(v);
}

//-Splits "a:b[:c]" into n numbers.
vector<double> SplitNumbers(const string& s,unsigned n,const char* what){
  vector<double> v;
  size_t start=0;
  for(;;){
    const size_t p=s.find(':',start);
    v.push_back(ToDouble(s.substr(start,p==string::npos? string::npos: p-start),what));
    if(p==string::npos)break;
    start=p+1;
  }
  if(v.size()!=n)throw runtime_error(string("expected ")+(n==2? "A:B": "A:B:C")+" for "+what);
  return(v);
}

//-Lattice nodes k*dp, k >= 1, up to length (floor, with a tolerance for
// 0.3/0.01 = 29.999...).
const double EPS=1e-9;
unsigned NodesUpTo(double length,double dp){ return(unsigned(floor(length/dp+EPS))); }

}  //-namespace

int main(int argc,char** argv){
  try{
    double dp=0;
    string dir=".",name="Lob3D",rightwall="exact",sides="column";
    double tankl=1.61,tankh=0.6,tankb=0.15,colw=0.6,colh=0.3;
    double rho0=1000,gamma=7,g=9.81,coefsound=20,hswl=0.3,coefh=1.0;
    if(argc<2){ Usage(); return(1); }
    for(int c=1;c<argc;c++){
      const char* a=argv[c];
      string v;
      if(a[0]=='-' && a[1]=='-')a++;           //-Accepts --opt:val too.
      if(!strcmp(a,"-h") || !strcmp(a,"-help")){ Usage(); return(0); }
      else if(ArgVal(a,"-dp",v))dp=ToDouble(v,"dp");
      else if(ArgVal(a,"-dir",v))dir=v;
      else if(ArgVal(a,"-name",v))name=v;
      else if(ArgVal(a,"-tank",v)){ const vector<double> t=SplitNumbers(v,3,"tank"); tankl=t[0]; tankh=t[1]; tankb=t[2]; }
      else if(ArgVal(a,"-column",v)){ const vector<double> t=SplitNumbers(v,2,"column"); colw=t[0]; colh=t[1]; }
      else if(ArgVal(a,"-sides",v))sides=v;
      else if(ArgVal(a,"-rightwall",v))rightwall=v;
      else if(ArgVal(a,"-rho0",v))rho0=ToDouble(v,"rho0");
      else if(ArgVal(a,"-gamma",v))gamma=ToDouble(v,"gamma");
      else if(ArgVal(a,"-g",v))g=ToDouble(v,"g");
      else if(ArgVal(a,"-coefsound",v))coefsound=ToDouble(v,"coefsound");
      else if(ArgVal(a,"-hswl",v))hswl=ToDouble(v,"hswl");
      else if(ArgVal(a,"-coefh",v))coefh=ToDouble(v,"coefh");
      else throw runtime_error(string("unknown option '")+argv[c]+"' (use -h)");
    }
    if(!(dp>0))throw runtime_error("-dp:<m> is required and must be > 0");
    if(rightwall!="exact" && rightwall!="lattice")throw runtime_error("-rightwall must be exact or lattice");
    if(sides!="column" && sides!="tank")throw runtime_error("-sides must be column or tank");
    if(!(tankb>0 && colw>0 && colh>0 && colw<tankl && colh<=tankh))throw runtime_error("column must fit inside the tank");

    //-Derived constants (GenCase's rules for 3D).
    const double h=coefh*sqrt(3.0*dp*dp);
    const double cs0=coefsound*sqrt(g*hswl);
    const double b=cs0*cs0*rho0/gamma;
    const double massfluid=rho0*dp*dp*dp;
    const double massbound=massfluid;

    //-Lattice along x and z.
    const unsigned nxf=NodesUpTo(colw,dp);       //-fluid x = dp..W
    const unsigned nzf=NodesUpTo(colh,dp);       //-fluid z = dp..H
    const unsigned nzw=NodesUpTo(tankh,dp);      //-wall nodes z = dp..Hw (plus z = 0)
    double xright=tankl;
    if(rightwall=="lattice")xright=floor(tankl/dp+0.5)*dp;
    //-Bed nodes x = i*dp, i = 0..nxb-1, with i*dp <= xright - dp/2.
    const unsigned nxb=NodesUpTo(xright-0.5*dp,dp)+1;
    if(!(nxf+1<nxb))throw runtime_error("column must fit inside the tank");

    //-Rows across (y): ys[0] and ys.back() are the side walls, the rows between
    // them hold the fluid and the frame of bed, upstream and downstream walls.
    vector<double> ys;
    if(sides=="column"){
      const unsigned nyf=max(unsigned(nearbyint(tankb/dp)),1u);   //-round half to even, as taichi_sph's count
      const double y0=0.5*tankb-0.5*(nyf+1)*dp;
      for(unsigned j=0;j<=nyf+1;j++)ys.push_back(y0+j*dp);
    }
    else{
      const unsigned nyf=NodesUpTo(tankb-0.5*dp,dp);
      if(nyf<1)throw runtime_error("the breadth holds no fluid row at this dp (-sides:tank)");
      for(unsigned j=0;j<=nyf;j++)ys.push_back(j*dp);
      ys.push_back(tankb);
    }
    const unsigned ny=unsigned(ys.size());
    const unsigned nyf=ny-2;

    vector<tdouble3> pos;
    vector<float> rho;
    const size_t nbexpect=size_t(2)*(nxb+1)*(nzw+1)+size_t(nyf)*(nxb+2*nzw+1);
    pos.reserve(nbexpect+size_t(nxf)*nyf*nzf);
    //-Fixed boundary (mkbound 0).
    for(unsigned j=0;j<ny;j++){
      const double y=ys[j];
      if(j==0 || j==ny-1){
        //-Side wall: the whole plane over the bed's and the end walls' nodes.
        for(unsigned k=0;k<=nzw;k++){
          for(unsigned i=0;i<nxb;i++)pos.push_back(TDouble3(i*dp,y,k*dp));
          pos.push_back(TDouble3(xright,y,k*dp));
        }
      }
      else{
        for(unsigned i=0;i<nxb;i++)pos.push_back(TDouble3(i*dp,y,0));      //-bed
        for(unsigned k=1;k<=nzw;k++)pos.push_back(TDouble3(0,y,k*dp));     //-upstream wall
        for(unsigned k=0;k<=nzw;k++)pos.push_back(TDouble3(xright,y,k*dp));//-downstream wall
      }
    }
    const unsigned nbound=unsigned(pos.size());
    if(nbound!=nbexpect)throw runtime_error("internal error: boundary count");
    rho.assign(nbound,float(rho0));
    //-Fluid (mkfluid 0), hydrostatic density.
    const double ztop=nzf*dp;
    for(unsigned k=1;k<=nzf;k++){
      const double z=k*dp;
      const float r=float(rho0*pow(1.0+rho0*g*(ztop-z)/b,1.0/gamma));
      for(unsigned j=1;j<=nyf;j++)for(unsigned i=1;i<=nxf;i++){
        pos.push_back(TDouble3(i*dp,ys[j],z));
        rho.push_back(r);
      }
    }
    const unsigned np=unsigned(pos.size());
    const unsigned nfluid=np-nbound;
    vector<unsigned> idp(np);
    for(unsigned p=0;p<np;p++)idp[p]=p;
    vector<tfloat3> vel(np,TFloat3(0));

    tdouble3 pmin=pos[0],pmax=pos[0];
    for(unsigned p=1;p<np;p++){
      const tdouble3 ps=pos[p];
      pmin=MinValues(pmin,ps);
      pmax=MaxValues(pmax,ps);
    }

    //-CASE.bi4, with the calls of the solver's own writer.
    fun::MkdirPath(dir);
    JPartDataBi4 pd;
    pd.ConfigBasic(0,1,"00000000","mkcase3d (GenCase stand-in)",name,false,0.0,dir);
    pd.GetData()->SetvText("Date","???"); //-Fixed so that the file is byte-reproducible.
    pd.ConfigParticles(np,nbound,0,0,nfluid,pmin,pmax,false,false);
    pd.ConfigCtes(dp,h,b,rho0,gamma,massbound,massfluid);
    pd.ConfigSimPeri(PERI_None,TDouble3(0),TDouble3(0),TDouble3(0));
    pd.ConfigSymmetry(false);
    pd.ConfigSplitting(false);
    pd.AddPartInfo(0,0,np,0,0,0,pmin,pmax,0,0);
    pd.AddPartData(np,idp.data(),pos.data(),vel.data(),rho.data());
    pd.SaveFileCase(name);

    //-CASE_case.txt (key=value) for mkxml3d.py.
    const string ftxt=fun::GetDirWithSlash(dir)+name+"_case.txt";
    FILE* f=fopen(ftxt.c_str(),"w");
    if(!f)throw runtime_error("cannot write "+ftxt);
    fprintf(f,"# written by mkcase3d (GenCase stand-in) for DualSPHysics 5.4\n");
    fprintf(f,"name=%s\n",name.c_str());
    fprintf(f,"data2d=0\n");
    fprintf(f,"dp=%.17g\n",dp);
    fprintf(f,"tank_length=%.17g\ntank_height=%.17g\ntank_breadth=%.17g\n",tankl,tankh,tankb);
    fprintf(f,"right_wall_x=%.17g\nright_wall_mode=%s\n",xright,rightwall.c_str());
    fprintf(f,"side_walls_mode=%s\nside_wall_y0=%.17g\nside_wall_y1=%.17g\n",sides.c_str(),ys[0],ys[ny-1]);
    fprintf(f,"column_width=%.17g\ncolumn_height=%.17g\n",colw,colh);
    fprintf(f,"np=%u\nnb=%u\nnbf=%u\nnfluid=%u\n",np,nbound,nbound,nfluid);
    fprintf(f,"nfluid_x=%u\nnfluid_y=%u\nnfluid_z=%u\n",nxf,nyf,nzf);
    fprintf(f,"nbed_x=%u\nnwall_z=%u\n",nxb,nzw);
    fprintf(f,"gravity_z=%.17g\nrhop0=%.17g\ngamma=%.17g\ncoefsound=%.17g\nhswl=%.17g\ncoefh=%.17g\n",-g,rho0,gamma,coefsound,hswl,coefh);
    fprintf(f,"speedsound=%.17g\nh=%.17g\nb=%.17g\nmassbound=%.17g\nmassfluid=%.17g\n",cs0,h,b,massbound,massfluid);
    fprintf(f,"posmin=%.17g,%.17g,%.17g\nposmax=%.17g,%.17g,%.17g\n",pmin.x,pmin.y,pmin.z,pmax.x,pmax.y,pmax.z);
    fprintf(f,"rho_fluid_min=%.9g\nrho_fluid_max=%.9g\n",rho[np-1],rho[nbound]);
    fclose(f);

    printf("mkcase3d: %s/%s.bi4  dp=%g  np=%u (bound=%u; fluid=%u = %u x %u x %u)\n"
      ,dir.c_str(),name.c_str(),dp,np,nbound,nfluid,nxf,nyf,nzf);
    printf("mkcase3d: h=%.6g  c0=%.6g  B=%.6g  mass=%.6g  x right=%.6g (%s)  y sides=%.6g, %.6g (%s)  rho fluid %.4f..%.4f\n"
      ,h,cs0,b,massfluid,xright,rightwall.c_str(),ys[0],ys[ny-1],sides.c_str(),rho[np-1],rho[nbound]);
    return(0);
  }
  catch(const std::exception& e){
    fprintf(stderr,"mkcase3d: error: %s\n",e.what());
    return(1);
  }
  catch(...){
    fprintf(stderr,"mkcase3d: unknown error\n");
    return(1);
  }
}
